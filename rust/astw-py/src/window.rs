//! `astw.Window`: one window's tick, grids and selected events, and its pickling.

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyTuple};

use crate::errors::{output_error, representation_error, restore_error};
use crate::events::records_array;
use crate::out::with_cell;

/// One ASTW window: the tick `t_end` shared by all patches, each patch's `lookback`, the
/// smoothed `density`, and the selected events (`indices` and `events` are made on first
/// access, from the partitioner's buffer; a window kept for more than `dt_max` of stream time
/// and 65,536 events holds a copy of its events instead). Windows pickle, as their grids,
/// indices and events.
///
/// >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
/// >>> w = next(astw.partition(events, astw.Config(width=640, height=480)))
/// >>> w.t_end, w.lookback.shape, len(w.indices) == len(w)
/// (1000, (120, 160), True)
#[pyclass(module = "astw", frozen, name = "Window")]
pub(crate) struct Window {
    inner: astw_core::Window,
    /// `indices`, made once on first access and shared read-only afterwards.
    indices: PyOnceLock<Py<PyArray1<i64>>>,
}

impl From<astw_core::Window> for Window {
    fn from(inner: astw_core::Window) -> Self {
        Window { inner, indices: PyOnceLock::new() }
    }
}

impl Window {
    fn grid<'py, T: numpy::Element + Copy>(&self, py: Python<'py>, values: &[T]) -> Bound<'py, PyArray2<T>> {
        let shape = (self.inner.rows, self.inner.cols);
        Array2::from_shape_vec(shape, values.to_vec()).expect("grid shape matches").into_pyarray(py)
    }
}

#[pymethods]
impl Window {
    /// `k`, counted from 0.
    #[getter]
    fn index(&self) -> u64 {
        self.inner.index
    }

    /// `T_k`: exclusive end of the window, shared by all patches.
    #[getter]
    fn t_end(&self) -> i64 {
        self.inner.t_end
    }

    /// `T_{k-1}` (`t_start` for the first window).
    #[getter]
    fn t_prev(&self) -> i64 {
        self.inner.t_prev
    }

    /// int64 `(gy, gx)`: each patch selects its events with `t_end - lookback <= t < t_end`.
    #[getter]
    fn lookback<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        self.grid(py, self.inner.lookback())
    }

    /// float64 `(gy, gx)`: the smoothed event density `Db_k` (events per pixel per time unit).
    #[getter]
    fn density<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.grid(py, self.inner.density())
    }

    /// int64 `(S,)`: stream positions of the selected events (0 = first event pushed), ascending.
    /// Made on first access and shared read-only afterwards: `.copy()` it to modify it.
    #[getter]
    fn indices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let indices = self.indices.get_or_try_init(py, || -> PyResult<Py<PyArray1<i64>>> {
            // Handed to NumPy without a copy; read-only, as every access returns this array.
            let indices = py.detach(|| self.inner.try_indices());
            let array = indices.ok_or_else(|| output_error("indices"))?.into_pyarray(py);
            array.call_method1("setflags", (false,))?;
            Ok(array.unbind())
        })?;
        Ok(indices.bind(py).clone())
    }

    /// `indices` written into `out`, memory the caller owns and reuses from window to window
    /// (a one-dimensional int64 NumPy array, a tensor through DLPack or a writable int64
    /// buffer, of at least `len(window)`; the rest of it is left as it was), returned as
    /// `out[:len(window)]`, a view (a tensor for a tensor). A live stream that reads every
    /// window's indices this way writes warm memory, where `indices` allocates afresh.
    ///
    /// >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
    /// >>> buffer = np.empty(len(events), np.int64)
    /// >>> for w in astw.partition(events, astw.Config(width=640, height=480)):
    /// ...     indices = w.indices_into(buffer)
    /// >>> bool((indices == w.indices).all()), indices.base is buffer
    /// (True, True)
    fn indices_into<'py>(&self, py: Python<'py>, out: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let array = crate::out::checked_indices(out)?;
        let (held, written) = {
            let mut writable = crate::out::borrow_for_writing(&array)?;
            let slots = writable.as_slice_mut()?;
            let inner = &self.inner;
            (slots.len(), py.detach(|| inner.indices_into(slots)))
        };
        let count = written.map_err(|count| {
            PyValueError::new_err(format!(
                "out= holds {held} indices but this window selects {count}: pass one of at least \
                 len(window) (no window selects more than the events pushed so far)"
            ))
        })?;
        crate::out::first(&crate::out::written(out, array.as_untyped(), None)?, count)
    }

    /// `EVENT_DTYPE` `(S,)`: the selected events in stream order (polarity as 0/1).
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let records = py.detach(|| self.inner.try_records()).ok_or_else(|| output_error("events"))?;
        records_array(py, records)
    }

    /// `(C, height, width)` in `dtype` (float32, or int16/uint8 rounded and saturated): this
    /// window as a frame, each patch over its own window
    /// `[t_end - lookback, t_end)`. `kind`: "count", "binary", "time_surface", "voxel" (bins,
    /// default 5) or "stacked_histogram" (bins, default 10; counts clipped at `cutoff`).
    /// `out`: a `(C, height, width)` array to write into instead (NumPy, a tensor through
    /// DLPack, any writable buffer; cleared first, its dtype the frame's), returned itself (a
    /// NumPy view for a buffer that is neither an array nor a tensor).
    ///
    /// >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
    /// >>> w = next(astw.partition(events, astw.Config(width=640, height=480)))
    /// >>> w.to_frame("voxel", bins=5).shape
    /// (5, 480, 640)
    /// >>> buffer = np.empty((2, 480, 640), np.int16)  # reused from window to window
    /// >>> w.to_frame("count", out=buffer) is buffer, int(buffer.sum()) == len(w)
    /// (True, True)
    #[pyo3(signature = (kind, *, bins=None, cutoff=None, dtype=None, tau=None, out=None))]
    #[allow(clippy::too_many_arguments)] // the keywords of Window.to_frame
    fn to_frame<'py>(
        &self,
        py: Python<'py>,
        kind: &Bound<'py, PyAny>,
        bins: Option<&Bound<'py, PyAny>>,
        cutoff: Option<&Bound<'py, PyAny>>,
        dtype: Option<&Bound<'py, PyAny>>,
        tau: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let dtype = crate::out::frame_dtype(dtype, out)?;
        let representation = crate::frames::representation(kind, bins, cutoff, tau)?;
        let sensor = self.inner.sensor;
        let shape = (representation.channels(), sensor.height as usize, sensor.width as usize);
        let inner = &self.inner;
        if let Some(out) = out {
            let array = crate::out::checked(out, shape, None)?;
            with_cell!(dtype, C => {
                let typed = array.cast::<numpy::PyArrayDyn<C>>()?;
                let mut writable = crate::out::borrow_for_writing(typed)?;
                let cells = writable.as_slice_mut()?;
                py.detach(|| inner.render_into(representation, cells)).map_err(representation_error)?;
            });
            return crate::out::written(out, &array, None);
        }
        with_cell!(dtype, C => {
            let frame = py.detach(|| inner.to_frame::<C>(representation)).map_err(representation_error)?;
            let frame = Array3::from_shape_vec(shape, frame).expect("frame is (C, H, W)").into_pyarray(py);
            Ok(frame.into_any())
        })
    }

    /// Pickles as its public parts (grids, indices, events), restored by `_restore_window`
    /// as a window holding its own copy of its events.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let inner = &self.inner;
        let (indices, records) = py.detach(|| (inner.indices(), inner.records()));
        let bytes_of = |values: Vec<[u8; 8]>| PyBytes::new(py, values.as_flattened());
        let astw_core::Sensor { width, height, patch_size } = inner.sensor;
        let parts = (
            (inner.index, inner.t_prev, inner.t_end),
            (width, height, patch_size),
            bytes_of(inner.lookback().iter().map(|value| value.to_le_bytes()).collect()),
            bytes_of(inner.density().iter().map(|value| value.to_le_bytes()).collect()),
            bytes_of(indices.iter().map(|value| value.to_le_bytes()).collect()),
            PyBytes::new(py, &records),
        );
        Ok((py.import("astw._astw")?.getattr("_restore_window")?, parts.into_pyobject(py)?))
    }

    /// Number of selected events.
    fn __len__(&self, py: Python<'_>) -> usize {
        let inner = &self.inner;
        py.detach(|| inner.with_selection(|selection| selection.count()))
    }

    fn __repr__(&self) -> String {
        let lookback = self.inner.lookback();
        let (min, max) = lookback.iter().fold((i64::MAX, i64::MIN), |(lo, hi), &l| (lo.min(l), hi.max(l)));
        format!(
            "Window(index={}, t_prev={}, t_end={}, grid={}x{}, lookback={}..{})",
            self.inner.index, self.inner.t_prev, self.inner.t_end, self.inner.rows, self.inner.cols, min, max
        )
    }
}

/// A `Window` from the parts its `__reduce__` gives (what `pickle.loads` calls).
#[pyfunction]
pub(crate) fn _restore_window(
    py: Python<'_>,
    ticks: (u64, i64, i64),
    sensor: (u32, u32, u32),
    lookback: &[u8],
    density: &[u8],
    indices: &[u8],
    records: &[u8],
) -> PyResult<Window> {
    let words = |bytes: &[u8]| -> PyResult<Vec<[u8; 8]>> {
        let (words, rest) = bytes.as_chunks::<8>();
        if rest.is_empty() {
            Ok(words.to_vec())
        } else {
            Err(PyValueError::new_err("not the parts of an astw Window: grids of whole 8-byte values expected"))
        }
    };
    let lookback: Vec<i64> = words(lookback)?.into_iter().map(i64::from_le_bytes).collect();
    let density: Vec<f64> = words(density)?.into_iter().map(f64::from_le_bytes).collect();
    let indices: Vec<i64> = words(indices)?.into_iter().map(i64::from_le_bytes).collect();
    let (width, height, patch_size) = sensor;
    let sensor = astw_core::Sensor { width, height, patch_size };
    let window = py
        .detach(|| astw_core::Window::restore(ticks, sensor, &lookback, &density, &indices, records))
        .map_err(restore_error)?;
    Ok(Window::from(window))
}
