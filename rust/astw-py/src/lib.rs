//! PyO3 layer of astw: NumPy arrays in, an `astw-core` call with the GIL released, arrays out,
//! core errors mapped to the Python exceptions SPEC.md names. No algorithm lives here.

use astw_core::io::{DecodeError, Format, Monotonic, Reader, ReaderOptions};
use astw_core::{
    Config, ConfigError, EventsView, FramesError, InputError, RecordsView, Representation, RepresentationError,
    EVENT_RECORD_SIZE,
};
use numpy::ndarray::{Array2, Array3, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{
    PyFileNotFoundError, PyMemoryError, PyOSError, PyOverflowError, PyPermissionError, PyRuntimeError, PyTypeError,
    PyValueError,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyBytes, PyTuple};

fn config_error(error: ConfigError) -> PyErr {
    PyValueError::new_err(error.to_string())
}

fn input_error(error: InputError) -> PyErr {
    match error {
        InputError::Finished => PyRuntimeError::new_err(error.to_string()),
        InputError::TooManyWindows { .. } => PyMemoryError::new_err(error.to_string()),
        _ => PyValueError::new_err(error.to_string()),
    }
}

fn representation_error(error: RepresentationError) -> PyErr {
    PyValueError::new_err(error.to_string())
}

fn frames_error(error: FramesError) -> PyErr {
    match error {
        FramesError::Input(error) => input_error(error),
        FramesError::Threads { .. } => PyRuntimeError::new_err(error.to_string()),
        FramesError::TooLarge { .. } => PyMemoryError::new_err(error.to_string()),
        _ => PyValueError::new_err(error.to_string()),
    }
}

type ConfigArguments = (i64, i64, i64, f64, i64, i64, i64, f64, i64);

fn config_of(arguments: ConfigArguments) -> PyResult<Config> {
    let (width, height, patch_size, gamma, t_ref, dt_min, dt_max, alpha, kernel) = arguments;
    Config::from_raw(width, height, patch_size, gamma, t_ref, dt_min, dt_max, alpha, kernel).map_err(config_error)
}

type Columns<'py> =
    (PyReadonlyArray1<'py, u16>, PyReadonlyArray1<'py, u16>, PyReadonlyArray1<'py, i64>, PyReadonlyArray1<'py, u8>);

/// Frames of a whole stream given as packed records or as columns; see `astw.frames`.
#[pyfunction]
#[pyo3(signature = (config, kind, bins, cutoff, t0, at, threads, records=None, columns=None))]
#[allow(clippy::too_many_arguments)]
fn frames<'py>(
    py: Python<'py>,
    config: ConfigArguments,
    kind: &str,
    bins: Option<i64>,
    cutoff: i64,
    t0: Option<i64>,
    at: Option<PyReadonlyArray1<'py, i64>>,
    threads: usize,
    records: Option<PyReadonlyArray1<'py, u8>>,
    columns: Option<Columns<'py>>,
) -> PyResult<FramesOut<'py>> {
    let config = config_of(config)?;
    let representation = Representation::parse(kind, bins, cutoff).map_err(representation_error)?;
    let at: Option<Vec<i64>> = at.as_ref().map(|times| times.as_array().to_vec());
    match (&records, &columns) {
        (Some(records), None) => {
            let events = RecordsView::new(records.as_slice()?).map_err(input_error)?;
            render_frames(py, &config, t0, &events, representation, at.as_deref(), threads)
        }
        (None, Some((x, y, t, p))) => {
            let events = EventsView { x: x.as_array(), y: y.as_array(), t: t.as_array(), p: p.as_array() };
            render_frames(py, &config, t0, &events, representation, at.as_deref(), threads)
        }
        _ => Err(PyValueError::new_err("give either records or columns")),
    }
}

/// Plans the frames, allocates them as a zeroed NumPy array (NumPy's allocator advises huge
/// pages for large arrays: a 708 MB output takes 354 page faults instead of 173,000, the bulk
/// of the time the frames took in a Rust `Vec`) and renders into it with the GIL released.
/// The array is made as soon as the frames are counted, on the calling thread (attached
/// again for that), and faulted in while the events are still being grouped by patch.
fn render_frames<'py>(
    py: Python<'py>,
    config: &Config,
    t0: Option<i64>,
    events: &impl astw_core::EventSource,
    representation: Representation,
    at: Option<&[i64]>,
    threads: usize,
) -> PyResult<FramesOut<'py>> {
    let (channels, height, width) = (representation.channels(), config.height as usize, config.width as usize);
    let allocate = |frames: usize, _: usize, grouping: &(dyn Fn() -> bool + Sync)| {
        Python::attach(|py| -> PyResult<Py<PyArray4<f32>>> {
            // numpy.zeros itself, so that an output too large for memory raises MemoryError.
            let shape = (frames, channels, height, width);
            let data = py.import("numpy")?.getattr("zeros")?.call1((shape, "float32"))?;
            let data = data.cast_into::<PyArray4<f32>>()?;
            {
                let mut writable = data.readwrite();
                let out = writable.as_slice_mut().expect("a fresh array is contiguous");
                py.detach(|| astw_core::prefault_while(out, grouping));
            }
            Ok(data.unbind())
        })
    };
    let (plan, data) = py
        .detach(|| astw_core::FramePlan::new_preparing(config, t0, events, representation, at, threads, allocate))
        .map_err(frames_error)?;
    let data = data?.into_bound(py);
    let t_end = {
        let mut writable = data.readwrite();
        let out = writable.as_slice_mut().expect("a fresh array is contiguous");
        py.detach(|| plan.render_into_zeroed(events, out)).map_err(frames_error)?
    };
    Ok((t_end.into_pyarray(py), data))
}

fn frames_out<'py>(
    py: Python<'py>,
    frames: astw_core::Frames,
    shape: (usize, usize, usize),
) -> (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray4<f32>>) {
    let shape = (frames.t_end.len(), shape.0, shape.1, shape.2);
    let data = Array4::from_shape_vec(shape, frames.data).expect("frames fill (K, C, H, W)");
    (frames.t_end.into_pyarray(py), data.into_pyarray(py))
}

type FramesOut<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray4<f32>>);
type StreamOut<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray4<f32>>, Bound<'py, PyArray3<i64>>);

/// The streaming frame engine behind `astw.FrameStream`.
#[pyclass(module = "astw._astw")]
struct FrameEngine {
    inner: astw_core::FrameStream,
    shape: (usize, usize, usize),
    grid: (usize, usize),
}

impl FrameEngine {
    /// Frames, their `t_end` and their lookback grids `(k, gy, gx)`.
    fn out<'py>(&self, py: Python<'py>, mut frames: astw_core::Frames) -> StreamOut<'py> {
        let lookback = std::mem::take(&mut frames.lookback);
        let grids = (frames.t_end.len(), self.grid.0, self.grid.1);
        let lookback = Array3::from_shape_vec(grids, lookback).expect("one grid per frame").into_pyarray(py);
        let (t_end, data) = frames_out(py, frames, self.shape);
        (t_end, data, lookback)
    }
}

#[pymethods]
impl FrameEngine {
    #[new]
    #[pyo3(signature = (config, kind, bins, cutoff, t0, at))]
    fn new(
        config: ConfigArguments,
        kind: &str,
        bins: Option<i64>,
        cutoff: i64,
        t0: Option<i64>,
        at: Option<PyReadonlyArray1<'_, i64>>,
    ) -> PyResult<Self> {
        let config = config_of(config)?;
        let representation = Representation::parse(kind, bins, cutoff).map_err(representation_error)?;
        let shape = (representation.channels(), config.height as usize, config.width as usize);
        let grid = config.grid_shape();
        let at = at.map(|times| times.as_array().to_vec());
        let inner = astw_core::FrameStream::new(config, t0, representation, at).map_err(frames_error)?;
        Ok(FrameEngine { inner, shape, grid })
    }

    fn push<'py>(
        &mut self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, u16>,
        y: PyReadonlyArray1<'py, u16>,
        t: PyReadonlyArray1<'py, i64>,
        p: PyReadonlyArray1<'py, u8>,
    ) -> PyResult<StreamOut<'py>> {
        let events = EventsView { x: x.as_array(), y: y.as_array(), t: t.as_array(), p: p.as_array() };
        let inner = &mut self.inner;
        let frames = py.detach(|| inner.push(&events)).map_err(frames_error)?;
        Ok(self.out(py, frames))
    }

    fn push_records<'py>(&mut self, py: Python<'py>, records: PyReadonlyArray1<'py, u8>) -> PyResult<StreamOut<'py>> {
        let events = RecordsView::new(records.as_slice()?).map_err(input_error)?;
        let inner = &mut self.inner;
        let frames = py.detach(|| inner.push(&events)).map_err(frames_error)?;
        Ok(self.out(py, frames))
    }

    fn advance<'py>(&mut self, py: Python<'py>, t: i64) -> PyResult<StreamOut<'py>> {
        let inner = &mut self.inner;
        let frames = py.detach(|| inner.advance(t)).map_err(frames_error)?;
        Ok(self.out(py, frames))
    }

    fn flush<'py>(&mut self, py: Python<'py>) -> PyResult<StreamOut<'py>> {
        let inner = &mut self.inner;
        let frames = py.detach(|| inner.flush()).map_err(frames_error)?;
        Ok(self.out(py, frames))
    }

    #[getter]
    fn buffered(&self) -> u64 {
        self.inner.partitioner().buffered()
    }

    #[getter]
    fn pushed(&self) -> u64 {
        self.inner.partitioner().pushed()
    }

    #[getter]
    fn finished(&self) -> bool {
        self.inner.partitioner().is_finished()
    }
}

fn decode_error(error: DecodeError) -> PyErr {
    match &error {
        DecodeError::Io { source, .. } => match source.kind() {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(error.to_string()),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(error.to_string()),
            _ => PyOSError::new_err(error.to_string()),
        },
        _ => PyValueError::new_err(error.to_string()),
    }
}

fn records_array<'py>(py: Python<'py>, records: Vec<u8>) -> PyResult<Bound<'py, PyAny>> {
    let dtype = EVENT_DTYPE.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("astw._events")?.getattr("EVENT_DTYPE")?.unbind())
    })?;
    records.into_pyarray(py).call_method1("view", (dtype.bind(py),))
}

/// A DAT / EVT 2.0 / EVT 3.0 file decoded in bounded chunks (behind `astw.read`/`astw.stream`).
#[pyclass(module = "astw._astw")]
struct FileReader {
    inner: Reader,
}

#[pymethods]
impl FileReader {
    #[new]
    #[pyo3(signature = (path, format=None, width=None, height=None, monotonic="error", t_start=None, t_end=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        path: &str,
        format: Option<&str>,
        width: Option<u32>,
        height: Option<u32>,
        monotonic: &str,
        t_start: Option<i64>,
        t_end: Option<i64>,
    ) -> PyResult<Self> {
        let format = match format {
            None => None,
            Some(name) => Some(Format::parse(name).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "unknown format {name:?}; the Rust decoders read \"dat\", \"evt2\", \"evt3\""
                ))
            })?),
        };
        let monotonic = match monotonic {
            "error" => Monotonic::Error,
            "clamp" => Monotonic::Clamp,
            other => {
                return Err(PyValueError::new_err(format!("monotonic must be \"error\" or \"clamp\", got {other:?}")))
            }
        };
        let options = ReaderOptions { format, width, height, monotonic, t_start, t_end };
        let inner = py.detach(|| Reader::open(path, options)).map_err(decode_error)?;
        Ok(FileReader { inner })
    }

    /// The next chunk of about `max_events` events (`EVENT_DTYPE`); empty at the end.
    fn next_chunk<'py>(&mut self, py: Python<'py>, max_events: usize) -> PyResult<Bound<'py, PyAny>> {
        let inner = &mut self.inner;
        let records = py.detach(|| inner.next_chunk(max_events.max(1))).map_err(decode_error)?;
        records_array(py, records)
    }

    /// Every remaining event into `out` (a contiguous uint8 array of at least
    /// `max_remaining_bytes` bytes, e.g. `np.empty`); returns the bytes written.
    fn read_into(&mut self, py: Python<'_>, mut out: numpy::PyReadwriteArray1<'_, u8>) -> PyResult<usize> {
        let slice = out.as_slice_mut()?;
        let inner = &mut self.inner;
        py.detach(|| inner.read_into(slice)).map_err(decode_error)
    }

    /// Every remaining event, in one growing buffer (for files too large to size in advance).
    fn read_all<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let inner = &mut self.inner;
        let records = py.detach(|| inner.read_to_end()).map_err(decode_error)?;
        records_array(py, records)
    }

    /// Bytes the rest of the file can decode to at most (EVT 3.0 vectors: 12 events a word).
    #[getter]
    fn max_remaining_bytes(&self) -> u64 {
        self.inner.max_remaining_events().saturating_mul(EVENT_RECORD_SIZE as u64)
    }

    #[getter]
    fn width(&self) -> u32 {
        self.inner.width()
    }

    #[getter]
    fn height(&self) -> u32 {
        self.inner.height()
    }

    #[getter]
    fn format(&self) -> &'static str {
        self.inner.format().name()
    }

    #[getter]
    fn header(&self) -> Vec<String> {
        self.inner.header().lines.clone()
    }
}

/// Checks the parameters of `astw.Config` and returns the patch grid `(gy, gx)`.
///
/// >>> _astw.check_config(640, 480, 4, 1.7, 250_000, 1_000, 250_000, 0.5, 3)
/// (120, 160)
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn check_config(
    width: i64,
    height: i64,
    patch_size: i64,
    gamma: f64,
    t_ref: i64,
    dt_min: i64,
    dt_max: i64,
    alpha: f64,
    kernel: i64,
) -> PyResult<(usize, usize)> {
    let config = Config::from_raw(width, height, patch_size, gamma, t_ref, dt_min, dt_max, alpha, kernel)
        .map_err(config_error)?;
    Ok(config.grid_shape())
}

/// The streaming engine behind `astw.Partitioner`; takes canonical columns only
/// (x, y uint16, t int64, p uint8, any strides). Use `astw.Partitioner`, which accepts
/// every event layout SPEC.md lists.
#[pyclass(module = "astw._astw")]
struct Engine {
    inner: astw_core::Partitioner,
}

#[pymethods]
impl Engine {
    #[new]
    #[pyo3(signature = (width, height, patch_size, gamma, t_ref, dt_min, dt_max, alpha, kernel, t0=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        width: i64,
        height: i64,
        patch_size: i64,
        gamma: f64,
        t_ref: i64,
        dt_min: i64,
        dt_max: i64,
        alpha: f64,
        kernel: i64,
        t0: Option<i64>,
    ) -> PyResult<Self> {
        let config = Config::from_raw(width, height, patch_size, gamma, t_ref, dt_min, dt_max, alpha, kernel)
            .map_err(config_error)?;
        let inner = astw_core::Partitioner::new(config, t0).map_err(config_error)?;
        Ok(Engine { inner })
    }

    /// Appends one chunk of columns (read in place, GIL released); returns the completed windows.
    fn push(
        &mut self,
        py: Python<'_>,
        x: PyReadonlyArray1<'_, u16>,
        y: PyReadonlyArray1<'_, u16>,
        t: PyReadonlyArray1<'_, i64>,
        p: PyReadonlyArray1<'_, u8>,
    ) -> PyResult<Vec<Window>> {
        let events = EventsView { x: x.as_array(), y: y.as_array(), t: t.as_array(), p: p.as_array() };
        let inner = &mut self.inner;
        let windows = py.detach(|| inner.push(&events)).map_err(input_error)?;
        Ok(windows.into_iter().map(Window::from).collect())
    }

    /// Appends one chunk of packed `EVENT_DTYPE` records given as contiguous bytes.
    fn push_records(&mut self, py: Python<'_>, records: PyReadonlyArray1<'_, u8>) -> PyResult<Vec<Window>> {
        let events = RecordsView::new(records.as_slice()?).map_err(input_error)?;
        let inner = &mut self.inner;
        let windows = py.detach(|| inner.push(&events)).map_err(input_error)?;
        Ok(windows.into_iter().map(Window::from).collect())
    }

    /// Checks a chunk of columns as `push` would, without accepting it.
    fn check(
        &self,
        py: Python<'_>,
        x: PyReadonlyArray1<'_, u16>,
        y: PyReadonlyArray1<'_, u16>,
        t: PyReadonlyArray1<'_, i64>,
        p: PyReadonlyArray1<'_, u8>,
    ) -> PyResult<()> {
        let events = EventsView { x: x.as_array(), y: y.as_array(), t: t.as_array(), p: p.as_array() };
        let inner = &self.inner;
        py.detach(|| inner.check(&events)).map_err(input_error)
    }

    /// Checks a chunk of records as `push_records` would, without accepting it.
    fn check_records(&self, py: Python<'_>, records: PyReadonlyArray1<'_, u8>) -> PyResult<()> {
        let events = RecordsView::new(records.as_slice()?).map_err(input_error)?;
        let inner = &self.inner;
        py.detach(|| inner.check(&events)).map_err(input_error)
    }

    fn advance(&mut self, py: Python<'_>, t: i64) -> PyResult<Vec<Window>> {
        let inner = &mut self.inner;
        let windows = py.detach(|| inner.advance(t)).map_err(input_error)?;
        Ok(windows.into_iter().map(Window::from).collect())
    }

    fn flush(&mut self, py: Python<'_>) -> PyResult<Vec<Window>> {
        let inner = &mut self.inner;
        let windows = py.detach(|| inner.flush()).map_err(input_error)?;
        Ok(windows.into_iter().map(Window::from).collect())
    }

    #[getter]
    fn buffered(&self) -> u64 {
        self.inner.buffered()
    }

    #[getter]
    fn pushed(&self) -> u64 {
        self.inner.pushed()
    }

    #[getter]
    fn finished(&self) -> bool {
        self.inner.is_finished()
    }

    #[getter]
    fn next_tick(&self) -> Option<i64> {
        self.inner.next_tick()
    }
}

static EVENT_DTYPE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// One ASTW window: the tick `t_end` shared by all patches, each patch's `lookback`, the
/// smoothed `density`, and the selected events (`indices` and `events` are made on first
/// access, from the partitioner's buffer; a window kept for more than `dt_max` of stream time
/// and 65,536 events holds a copy of its events instead). Windows pickle, as their grids,
/// indices and events.
///
/// >>> w = next(astw.partition(events, cfg))
/// >>> w.t_end, w.lookback.shape, len(w.indices) == len(w)
#[pyclass(module = "astw", frozen, name = "Window")]
struct Window {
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
            let array = py.detach(|| self.inner.with_selection(|selection| selection.indices())).into_pyarray(py);
            array.call_method1("setflags", (false,))?;
            Ok(array.unbind())
        })?;
        Ok(indices.bind(py).clone())
    }

    /// `EVENT_DTYPE` `(S,)`: the selected events in stream order (polarity as 0/1).
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let records = py.detach(|| self.inner.with_selection(|selection| selection.records()));
        records_array(py, records)
    }

    /// float32 `(C, height, width)`: this window as a frame, each patch over its own window
    /// `[t_end - lookback, t_end)`. `kind`: "count", "binary", "time_surface", "voxel" (bins,
    /// default 5) or "stacked_histogram" (bins, default 10; counts clipped at `cutoff`).
    ///
    /// >>> w.to_frame("voxel", bins=5).shape
    /// (5, 480, 640)
    #[pyo3(signature = (kind, *, bins=None, cutoff=None))]
    fn to_frame<'py>(
        &self,
        py: Python<'py>,
        kind: &str,
        bins: Option<&Bound<'py, PyAny>>,
        cutoff: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let bins = bins.map(|bins| integer("bins", bins)).transpose()?;
        let cutoff = cutoff.map_or(Ok(10), |cutoff| integer("cutoff", cutoff))?;
        let representation = Representation::parse(kind, bins, cutoff).map_err(representation_error)?;
        let frame = py.detach(|| self.inner.to_frame(representation)).map_err(frames_error)?;
        let sensor = self.inner.sensor;
        let shape = (representation.channels(), sensor.height as usize, sensor.width as usize);
        Ok(Array3::from_shape_vec(shape, frame).expect("frame is (C, H, W)").into_pyarray(py))
    }

    /// Pickles as its public parts (grids, indices, events), restored by `_restore_window`
    /// as a window holding its own copy of its events.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let inner = &self.inner;
        let (indices, records) =
            py.detach(|| inner.with_selection(|selection| (selection.indices(), selection.records())));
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
fn _restore_window(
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
        .map_err(|error| PyValueError::new_err(error.to_string()))?;
    Ok(Window::from(window))
}

/// An integer argument, refused as the Python layer's `integer` refuses it: `TypeError` for
/// anything but an int (bool is not one), `ValueError` beyond 64 bits (pyo3's own conversion
/// raises a bare `OverflowError`, naming nothing).
fn integer(name: &str, value: &Bound<'_, PyAny>) -> PyResult<i64> {
    let refused = |rule: &str| {
        let shown = value.repr().map_or_else(|_| "?".to_string(), |repr| repr.to_string());
        format!("{name} must {rule}, got {shown}")
    };
    if value.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(refused("be an integer")));
    }
    value.extract::<i64>().map_err(|error| {
        if error.is_instance_of::<PyOverflowError>(value.py()) {
            PyValueError::new_err(refused(&format!("fit in 64 bits (-2^63 <= {name} < 2^63)")))
        } else {
            PyTypeError::new_err(refused("be an integer"))
        }
    })
}

/// Checks a representation's arguments and returns its number of channels C.
///
/// >>> _astw.channels("stacked_histogram", None, 10)
/// 20
#[pyfunction]
fn channels(kind: &str, bins: Option<i64>, cutoff: i64) -> PyResult<usize> {
    Ok(Representation::parse(kind, bins, cutoff).map_err(representation_error)?.channels())
}

#[pymodule]
fn _astw(module: &Bound<'_, PyModule>) -> PyResult<()> {
    module.add_function(wrap_pyfunction!(check_config, module)?)?;
    module.add_function(wrap_pyfunction!(channels, module)?)?;
    module.add_function(wrap_pyfunction!(_restore_window, module)?)?;
    module.add_function(wrap_pyfunction!(frames, module)?)?;
    module.add_class::<Engine>()?;
    module.add_class::<FrameEngine>()?;
    module.add_class::<FileReader>()?;
    module.add_class::<Window>()?;
    module.add("EVENT_RECORD_SIZE", EVENT_RECORD_SIZE)?;
    Ok(())
}
