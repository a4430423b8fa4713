//! `astw.frames` (a whole recording), `astw.FrameStream` (a live stream) and
//! `astw.channels`: windows rendered into NumPy arrays.

use std::sync::Mutex;

use astw_core::{FrameDtype, FramePlan, Representation};
use numpy::ndarray::{Array3, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray3, PyArray4, PyArrayDyn, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::config::Config;
use crate::errors::{frames_error, input_error, integer, optional_time, representation_error, threads};
use crate::events::{with_view, Events};
use crate::partition::{lock, refuse_pickling};

/// A representation from Python arguments: `kind` a string, `bins` and `cutoff` integers,
/// their values checked by the core.
pub(crate) fn representation(
    kind: &Bound<'_, PyAny>,
    bins: Option<&Bound<'_, PyAny>>,
    cutoff: Option<&Bound<'_, PyAny>>,
    tau: Option<&Bound<'_, PyAny>>,
) -> PyResult<Representation> {
    let kind: String = kind.extract().map_err(|_| {
        let shown = kind.repr().map_or_else(|_| "?".to_string(), |repr| repr.to_string());
        PyTypeError::new_err(format!(
            "kind must be one of count, binary, time_surface, exp_time_surface, voxel, stacked_histogram; got {shown}"
        ))
    })?;
    let bins = bins.filter(|bins| !bins.is_none()).map(|bins| integer("bins", bins)).transpose()?;
    let cutoff = cutoff.filter(|cutoff| !cutoff.is_none()).map_or(Ok(10), |cutoff| integer("cutoff", cutoff))?;
    let tau = tau.filter(|tau| !tau.is_none()).map(|tau| integer("tau", tau)).transpose()?;
    Representation::parse(&kind, bins, cutoff, tau).map_err(representation_error)
}

/// The number of channels C of a representation's frames (see ``astw.channels``).
#[pyfunction]
#[pyo3(signature = (kind, *, bins=None, cutoff=None, tau=None))]
pub(crate) fn channels(
    kind: &Bound<'_, PyAny>,
    bins: Option<&Bound<'_, PyAny>>,
    cutoff: Option<&Bound<'_, PyAny>>,
    tau: Option<&Bound<'_, PyAny>>,
) -> PyResult<usize> {
    Ok(representation(kind, bins, cutoff, tau)?.channels())
}

/// The element type asked for: a NumPy dtype or its name; None is float32.
pub(crate) fn dtype(value: Option<&Bound<'_, PyAny>>) -> PyResult<FrameDtype> {
    let Some(value) = value.filter(|value| !value.is_none()) else { return Ok(FrameDtype::Float32) };
    let refused = |error: String| PyValueError::new_err(error);
    let name: String = match value.extract::<String>() {
        Ok(name) => name,
        Err(_) => value.py().import("numpy")?.getattr("dtype")?.call1((value,))?.getattr("name")?.extract()?,
    };
    FrameDtype::parse(&name).map_err(|error| refused(error.to_string()))
}

/// `frames` (float32, any shape) in `dtype`: itself for float32, else a new array of the
/// same shape, narrowed with the GIL released.
pub(crate) fn narrowed<'py>(frames: Bound<'py, PyAny>, dtype: FrameDtype) -> PyResult<Bound<'py, PyAny>> {
    let py = frames.py();
    if dtype == FrameDtype::Float32 {
        return Ok(frames);
    }
    let source = frames.cast_into::<PyArrayDyn<f32>>()?;
    let shape = source.getattr("shape")?;
    let out = py.import("numpy")?.getattr("empty")?.call1((shape, dtype.name()))?;
    let values = source.readonly();
    let values = values.as_slice()?;
    match dtype {
        FrameDtype::Uint8 => {
            let out = out.cast::<PyArrayDyn<u8>>()?;
            let mut writable = out.readwrite();
            let target = writable.as_slice_mut()?;
            py.detach(|| astw_core::narrow_u8(values, target));
        }
        FrameDtype::Int16 => {
            let out = out.cast::<PyArrayDyn<i16>>()?;
            let mut writable = out.readwrite();
            let target = writable.as_slice_mut()?;
            py.detach(|| astw_core::narrow_i16(values, target));
        }
        FrameDtype::Float32 => unreachable!("returned above"),
    }
    Ok(out)
}

type FramesOut<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyAny>);

/// Frames of a whole recording (see ``astw.frames``): planned with the GIL released, the
/// output made by NumPy (whose allocator asks the kernel for huge pages, and whose failure
/// raises ``MemoryError``), then rendered into it with the GIL released again.
#[pyfunction]
#[pyo3(signature = (events, config, kind, *, bins=None, cutoff=None, t0=None, at=None, threads=None, dtype=None, tau=None))]
#[allow(clippy::too_many_arguments)] // the keywords of astw.frames
pub(crate) fn frames<'py>(
    py: Python<'py>,
    events: Events<'py>,
    config: &Bound<'py, PyAny>,
    kind: &Bound<'py, PyAny>,
    bins: Option<&Bound<'py, PyAny>>,
    cutoff: Option<&Bound<'py, PyAny>>,
    t0: Option<&Bound<'py, PyAny>>,
    at: Option<PyReadonlyArray1<'py, i64>>,
    threads: Option<&Bound<'py, PyAny>>,
    dtype: Option<&Bound<'py, PyAny>>,
    tau: Option<&Bound<'py, PyAny>>,
) -> PyResult<FramesOut<'py>> {
    let config = Config::of(config)?;
    let dtype = self::dtype(dtype)?;
    let representation = representation(kind, bins, cutoff, tau)?;
    let t0 = optional_time("t0", t0)?;
    let threads = self::threads(threads)?;
    let at = at.as_ref().map(|times| times.as_slice()).transpose()?;
    let (height, width) = (config.height as usize, config.width as usize);
    with_view!(&events, |view| {
        let plan =
            py.detach(|| FramePlan::new(&config, t0, &view, representation, at, threads)).map_err(frames_error)?;
        let shape = (plan.len(), representation.channels(), height, width);
        let data = py.import("numpy")?.getattr("zeros")?.call1((shape, "float32"))?.cast_into::<PyArray4<f32>>()?;
        let t_end = {
            let mut writable = data.readwrite();
            let out = writable.as_slice_mut().expect("a fresh array is contiguous");
            py.detach(|| plan.render_into_zeroed(&view, out)).map_err(frames_error)?
        };
        Ok((t_end.into_pyarray(py), narrowed(data.into_any(), dtype)?))
    })
}

type StreamOut<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyAny>);

struct Live {
    stream: astw_core::FrameStream,
    /// The lookback grids of the frames the last call returned, `(k, gy, gx)` row-major.
    lookback: Vec<i64>,
    /// Counts the calls that change the stream: a batch iterator goes on only while no other
    /// call has come between (its chunk was checked against the stream as it was).
    generation: u64,
}

/// Frames of a live stream (see ``astw.FrameStream``): the core's stream behind a mutex.
#[pyclass(module = "astw._astw", frozen, subclass, name = "FrameStream")]
pub(crate) struct FrameStream {
    live: Mutex<Live>,
    config: Py<Config>,
    kind: String,
    shape: (usize, usize, usize),
    grid: (usize, usize),
    dtype: FrameDtype,
    t0: Option<i64>,
}

impl FrameStream {
    /// Runs `work` on the stream with the GIL released, keeping the lookback grids of what it
    /// returns under the same lock.
    fn call<'py>(
        &self,
        py: Python<'py>,
        work: impl FnOnce(&mut astw_core::FrameStream) -> Result<astw_core::Frames, astw_core::FramesError> + Send,
    ) -> PyResult<StreamOut<'py>> {
        let frames = py
            .detach(|| {
                let mut live = lock(&self.live);
                live.generation += 1;
                let mut frames = work(&mut live.stream)?;
                live.lookback = std::mem::take(&mut frames.lookback);
                Ok(frames)
            })
            .map_err(frames_error)?;
        self.arrays(py, frames)
    }

    /// A call's frames as NumPy arrays `(t_end, frames)` in the stream's dtype.
    fn arrays<'py>(&self, py: Python<'py>, mut frames: astw_core::Frames) -> PyResult<StreamOut<'py>> {
        let (channels, height, width) = self.shape;
        let data =
            Array4::from_shape_vec((frames.t_end.len(), channels, height, width), std::mem::take(&mut frames.data))
                .expect("frames fill (K, C, H, W)");
        Ok((frames.t_end.into_pyarray(py), narrowed(data.into_pyarray(py).into_any(), self.dtype)?))
    }
}

#[pymethods]
impl FrameStream {
    #[new]
    #[pyo3(signature = (config, kind, *, bins=None, cutoff=None, t0=None, at=None, dtype=None, tau=None))]
    #[allow(clippy::too_many_arguments)] // the keywords of astw.FrameStream
    fn new(
        py: Python<'_>,
        config: &Bound<'_, PyAny>,
        kind: &Bound<'_, PyAny>,
        bins: Option<&Bound<'_, PyAny>>,
        cutoff: Option<&Bound<'_, PyAny>>,
        t0: Option<&Bound<'_, PyAny>>,
        at: Option<PyReadonlyArray1<'_, i64>>,
        dtype: Option<&Bound<'_, PyAny>>,
        tau: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let core = Config::of(config)?;
        let dtype = self::dtype(dtype)?;
        let representation = representation(kind, bins, cutoff, tau)?;
        let t0 = optional_time("t0", t0)?;
        let kind = kind.extract::<String>()?;
        let shape = (representation.channels(), core.height as usize, core.width as usize);
        let grid = core.grid_shape();
        let at = at.map(|times| times.as_array().to_vec());
        let stream = astw_core::FrameStream::new(core.clone(), t0, representation, at).map_err(frames_error)?;
        Ok(FrameStream {
            live: Mutex::new(Live { stream, lookback: Vec::new(), generation: 0 }),
            config: Py::new(py, Config { inner: core })?,
            kind,
            shape,
            grid,
            dtype,
            t0,
        })
    }

    /// Appends a chunk (as ``astw._events.prepare`` lays it out); returns the frames it
    /// completes. A refused chunk changes nothing.
    fn push<'py>(&self, py: Python<'py>, events: Events<'py>) -> PyResult<StreamOut<'py>> {
        with_view!(&events, |view| self.call(py, |stream| stream.push(&view)))
    }

    /// Checks a chunk as ``push`` would, without taking it: raises what ``push`` would raise.
    fn check(&self, py: Python<'_>, events: Events<'_>) -> PyResult<()> {
        with_view!(&events, |view| py.detach(|| lock(&self.live).stream.partitioner().check(&view)))
            .map_err(input_error)
    }

    /// Appends a chunk a bounded batch at a time: an iterator of ``(t_end, frames)`` batches of
    /// at most ``max_bytes`` of float32 frames each (and at least one frame), however many
    /// windows the chunk completes. The chunk is checked whole first; a refused chunk changes
    /// nothing. Another call on the stream (or another ``batches``) ends the iterator: its next
    /// step raises ``RuntimeError``.
    #[pyo3(signature = (events, max_bytes=1 << 28))]
    fn batches(slf: &Bound<'_, Self>, events: Events<'_>, max_bytes: usize) -> PyResult<FrameBatches> {
        let py = slf.py();
        let this = slf.get();
        let (steps, generation) = with_view!(&events, |view| py.detach(|| {
            let mut live = lock(&this.live);
            live.generation += 1;
            live.stream.batches(&view, max_bytes).map(|steps| (steps, live.generation))
        }))
        .map_err(frames_error)?;
        Ok(FrameBatches { stream: slf.clone().unbind(), events: events.hold(), steps: Mutex::new(steps), generation })
    }

    /// Declares that no event earlier than ``t`` will come; returns the frames that completes.
    ///
    /// >>> t_end, x = FrameStream(Config(width=8, height=8), t0=0).advance(1_000)
    fn advance<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<StreamOut<'py>> {
        let t = crate::errors::time("t", t)?;
        self.call(py, |stream| stream.advance(t))
    }

    /// Ends the stream and returns the remaining frames.
    ///
    /// >>> t_end, x = stream.flush()
    fn flush<'py>(&self, py: Python<'py>) -> PyResult<StreamOut<'py>> {
        self.call(py, |stream| stream.flush())
    }

    /// Lookback grids ``(k, gy, gx)`` of the frames the last call returned.
    #[getter]
    fn lookback<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<i64>> {
        let lookback = lock(&self.live).lookback.clone();
        let shape = (lookback.len() / (self.grid.0 * self.grid.1), self.grid.0, self.grid.1);
        Array3::from_shape_vec(shape, lookback).expect("one grid per frame").into_pyarray(py)
    }

    /// The ``astw.Config`` this stream runs.
    #[getter]
    fn config(&self, py: Python<'_>) -> Py<Config> {
        self.config.clone_ref(py)
    }

    /// Where the clock started, if given.
    #[getter]
    fn t0(&self) -> Option<i64> {
        self.t0
    }

    /// The representation's name.
    #[getter]
    fn kind(&self) -> &str {
        &self.kind
    }

    /// Events held in the buffer now.
    #[getter]
    fn buffered(&self, py: Python<'_>) -> u64 {
        py.detach(|| lock(&self.live).stream.partitioner().buffered())
    }

    /// Events accepted so far.
    #[getter]
    fn pushed(&self, py: Python<'_>) -> u64 {
        py.detach(|| lock(&self.live).stream.partitioner().pushed())
    }

    /// True after ``flush()``.
    #[getter]
    fn finished(&self, py: Python<'_>) -> bool {
        py.detach(|| lock(&self.live).stream.partitioner().is_finished())
    }

    fn __reduce__(&self) -> PyResult<()> {
        Err(refuse_pickling("FrameStream"))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let config = self.config.bind(py).repr()?;
        let (pushed, buffered, finished) = py.detach(|| {
            let live = lock(&self.live);
            let partitioner = live.stream.partitioner();
            (partitioner.pushed(), partitioner.buffered(), partitioner.is_finished())
        });
        let finished = if finished { "True" } else { "False" };
        Ok(format!("FrameStream({config}, {:?}, pushed={pushed}, buffered={buffered}, finished={finished})", self.kind))
    }
}

/// The batches of one chunk pushed into a ``FrameStream`` (see ``FrameStream.batches``).
#[pyclass(module = "astw._astw", frozen, name = "FrameBatches")]
pub(crate) struct FrameBatches {
    stream: Py<FrameStream>,
    events: crate::events::HeldEvents,
    steps: Mutex<astw_core::Steps>,
    generation: u64,
}

#[pymethods]
impl FrameBatches {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<Option<StreamOut<'py>>> {
        let stream = self.stream.bind(py).get();
        let events = self.events.borrow(py)?;
        let batch = with_view!(&events, |view| py.detach(|| {
            let mut live = lock(&stream.live);
            if live.generation != self.generation {
                return Err(());
            }
            let mut steps = lock(&self.steps);
            let Some(mut frames) = live.stream.next_batch(&mut steps, &view) else { return Ok(None) };
            live.lookback = std::mem::take(&mut frames.lookback);
            Ok(Some(frames))
        }));
        let batch = batch.map_err(|()| {
            PyRuntimeError::new_err(
                "the stream was pushed, advanced or flushed (or batched again) while these batches were taken; \
                 take a chunk's batches to the end before the next call",
            )
        })?;
        batch.map(|frames| stream.arrays(py, frames)).transpose()
    }
}

/// RVT's stacked histogram of a chunk of events (see ``astw.rvt_stacked_histogram``):
/// uint8 ``(2 * bins, height, width)``.
#[pyfunction]
#[pyo3(signature = (events, height, width, *, bins=10, cutoff=10))]
pub(crate) fn rvt_stacked_histogram<'py>(
    py: Python<'py>,
    events: Events<'py>,
    height: usize,
    width: usize,
    bins: usize,
    cutoff: u8,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    if !(1..=1024).contains(&bins) || cutoff == 0 || height == 0 || width == 0 || height > 65535 || width > 65535 {
        return Err(PyValueError::new_err(format!(
            "bins must be 1..=1024, cutoff 1..=255 and the sensor 1..=65535 pixels each way, got bins={bins}, \
             cutoff={cutoff}, {width} x {height}"
        )));
    }
    let mut out = vec![0u8; 2 * bins * height * width];
    let checked: PyResult<()> = with_view!(&events, |view| {
        use astw_core::EventSource;
        view.check_layout().map_err(crate::errors::input_error)?;
        let n = view.len();
        let outside = (0..n).find(|&i| usize::from(view.x(i)) >= width || usize::from(view.y(i)) >= height);
        if let Some(i) = outside {
            return Err(PyValueError::new_err(format!("event {i} lies outside the {width} x {height} sensor")));
        }
        if let Some(i) = (1..n).find(|&i| view.t(i) < view.t(i - 1)) {
            return Err(PyValueError::new_err(format!(
                "t[{i}] is below t[{}]: RVT's histogram needs events in time order",
                i - 1
            )));
        }
        py.detach(|| astw_core::rvt_stacked_histogram(&view, bins, cutoff, height, width, &mut out));
        Ok(())
    });
    checked?;
    Ok(Array3::from_shape_vec((2 * bins, height, width), out).expect("(2 * bins, H, W)").into_pyarray(py))
}
