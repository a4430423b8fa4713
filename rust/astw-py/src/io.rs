//! Event files: the reader options and their rules, the Rust decoders behind `astw.read` and
//! `astw.stream` (`Reader`), the same file policy for the formats Python libraries decode
//! (`ColumnPolicy`), and which is which (`detect_format`).

use astw_core::io::{ColumnPolicy as CorePolicy, Format, Monotonic, Reader as CoreReader, ReaderOptions, FORMATS};
use astw_core::EVENT_RECORD_SIZE;
use numpy::PyReadonlyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;

use crate::errors::{choice, decode_error, integer_as, pixels};
use crate::events::records_array;
use crate::interrupt::detach;
use crate::shared::lock;

/// The reader options of `astw.read`/`astw.stream`, each refused with what is accepted.
fn options(
    format: Option<&Bound<'_, PyAny>>,
    width: Option<&Bound<'_, PyAny>>,
    height: Option<&Bound<'_, PyAny>>,
    monotonic: Option<&Bound<'_, PyAny>>,
    t_start: Option<&Bound<'_, PyAny>>,
    t_end: Option<&Bound<'_, PyAny>>,
) -> PyResult<ReaderOptions> {
    let format = format.filter(|format| !format.is_none());
    let refusal = |shown| format!("unknown format {shown}; choose one of {}", FORMATS.join(", "));
    let format = format.map(|format| choice(format, &FORMATS, refusal)).transpose()?;
    let pixels = |name: &str, value: Option<&Bound<'_, PyAny>>| {
        value.filter(|value| !value.is_none()).map(|value| pixels(name, value)).transpose()
    };
    let stamp = |name: &str, value: Option<&Bound<'_, PyAny>>| -> PyResult<Option<i64>> {
        let Some(value) = value.filter(|value| !value.is_none()) else { return Ok(None) };
        integer_as(name, value, "an integer timestamp (µs by convention)", "; for seconds use int(t * 1e6)").map(Some)
    };
    let (width, height) = (pixels("width", width)?, pixels("height", height)?);
    let (t_start, t_end) = (stamp("t_start", t_start)?, stamp("t_end", t_end)?);
    if let (Some(start), Some(end)) = (t_start, t_end) {
        if start > end {
            return Err(PyValueError::new_err(format!(
                "t_start = {start} is after t_end = {end}: the events kept satisfy t_start <= t < t_end"
            )));
        }
    }
    let refusal = |shown| format!("monotonic must be \"error\" or \"clamp\", got {shown}");
    let monotonic = match monotonic.filter(|rule| !rule.is_none()) {
        Some(rule) if choice(rule, &["error", "clamp"], refusal)? == "clamp" => Monotonic::Clamp,
        _ => Monotonic::Error,
    };
    let format = format.and_then(Format::parse);
    Ok(ReaderOptions { format, width, height, monotonic, t_start, t_end })
}

/// Checks reader options without opening anything (what `astw.read` does first).
#[pyfunction]
#[pyo3(signature = (format=None, width=None, height=None, monotonic=None, t_start=None, t_end=None))]
pub(crate) fn check_options(
    format: Option<&Bound<'_, PyAny>>,
    width: Option<&Bound<'_, PyAny>>,
    height: Option<&Bound<'_, PyAny>>,
    monotonic: Option<&Bound<'_, PyAny>>,
    t_start: Option<&Bound<'_, PyAny>>,
    t_end: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    options(format, width, height, monotonic, t_start, t_end).map(|_| ())
}

/// Which library decodes the file at ``path``: "prophesee" (the Rust decoders: DAT, EVT 2.0,
/// EVT 3.0), "hdf5", "aedat4" or "npy", from its first bytes, then its extension.
#[pyfunction]
pub(crate) fn detect_format(py: Python<'_>, path: PathBuf) -> PyResult<&'static str> {
    py.detach(|| astw_core::io::detect(path)).map(|container| container.name()).map_err(decode_error)
}

/// A DAT / EVT 2.0 / EVT 3.0 file decoded in bounded chunks (behind `astw.read`/`astw.stream`).
#[pyclass(module = "astw._astw", frozen, name = "Reader")]
pub(crate) struct Reader {
    inner: std::sync::Mutex<CoreReader>,
}

#[pymethods]
impl Reader {
    #[new]
    #[pyo3(signature = (path, format=None, width=None, height=None, monotonic=None, t_start=None, t_end=None))]
    #[allow(clippy::too_many_arguments)] // the keywords of astw.read
    fn new(
        py: Python<'_>,
        path: PathBuf,
        format: Option<&Bound<'_, PyAny>>,
        width: Option<&Bound<'_, PyAny>>,
        height: Option<&Bound<'_, PyAny>>,
        monotonic: Option<&Bound<'_, PyAny>>,
        t_start: Option<&Bound<'_, PyAny>>,
        t_end: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let options = options(format, width, height, monotonic, t_start, t_end)?;
        let inner = py.detach(|| CoreReader::open(path, options)).map_err(decode_error)?;
        Ok(Reader { inner: std::sync::Mutex::new(inner) })
    }

    /// The next chunk of about `max_events` events (`EVENT_DTYPE`); empty at the end.
    fn next_chunk<'py>(&self, py: Python<'py>, max_events: usize) -> PyResult<Bound<'py, PyAny>> {
        let records = py.detach(|| lock(&self.inner)?.next_chunk(max_events.max(1)).map_err(decode_error))?;
        records_array(py, records)
    }

    /// Every remaining event into `out` (a contiguous uint8 array of at least
    /// `max_remaining_bytes` bytes, e.g. `np.empty`); returns the bytes written.
    fn read_into(&self, py: Python<'_>, mut out: numpy::PyReadwriteArray1<'_, u8>) -> PyResult<usize> {
        let slice = out.as_slice_mut()?;
        detach(py, || lock(&self.inner)?.read_into(slice).map_err(decode_error))
    }

    /// Every remaining event, in one growing buffer (for files too large to size in advance).
    fn read_all<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let records = detach(py, || lock(&self.inner)?.read_to_end().map_err(decode_error))?;
        records_array(py, records)
    }

    /// Bytes the rest of the file can decode to at most (EVT 3.0 vectors: 12 events a word).
    #[getter]
    fn max_remaining_bytes(&self) -> PyResult<u64> {
        Ok(lock(&self.inner)?.max_remaining_events().saturating_mul(EVENT_RECORD_SIZE as u64))
    }

    #[getter]
    fn width(&self) -> PyResult<u32> {
        Ok(lock(&self.inner)?.width())
    }

    #[getter]
    fn height(&self) -> PyResult<u32> {
        Ok(lock(&self.inner)?.height())
    }

    #[getter]
    fn format(&self) -> PyResult<&'static str> {
        Ok(lock(&self.inner)?.format().name())
    }

    #[getter]
    fn header(&self) -> PyResult<Vec<String>> {
        Ok(lock(&self.inner)?.header().lines.clone())
    }
}

/// The file policy (sensor, time order, time range) for columns decoded by h5py, aedat or
/// NumPy: chunks in, ``EVENT_DTYPE`` records out, refused as the Rust decoders refuse.
#[pyclass(module = "astw._astw", frozen, name = "ColumnPolicy")]
pub(crate) struct ColumnPolicy {
    inner: std::sync::Mutex<CorePolicy>,
}

#[pymethods]
impl ColumnPolicy {
    #[new]
    #[pyo3(signature = (path, found=None, width=None, height=None, monotonic=None, t_start=None, t_end=None))]
    #[allow(clippy::too_many_arguments)] // the keywords of astw.read
    fn new(
        path: PathBuf,
        found: Option<(i64, i64)>,
        width: Option<&Bound<'_, PyAny>>,
        height: Option<&Bound<'_, PyAny>>,
        monotonic: Option<&Bound<'_, PyAny>>,
        t_start: Option<&Bound<'_, PyAny>>,
        t_end: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let options = options(None, width, height, monotonic, t_start, t_end)?;
        // Named as text in messages, as the readers name a file whose name is not UTF-8.
        let path = path.to_string_lossy();
        let found = match found {
            None => None,
            Some((w @ 1..=65535, h @ 1..=65535)) => Some((w as u32, h as u32)),
            Some((w, h)) => {
                return Err(PyValueError::new_err(format!(
                    "{path}: the file gives the sensor size {w} x {h}, outside 1..65535"
                )))
            }
        };
        let inner = CorePolicy::new(&path, &options, found).map_err(decode_error)?;
        Ok(ColumnPolicy { inner: std::sync::Mutex::new(inner) })
    }

    /// One chunk of int64 columns in, the kept events out (``EVENT_DTYPE``).
    fn apply<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, i64>,
        y: PyReadonlyArray1<'py, i64>,
        t: PyReadonlyArray1<'py, i64>,
        p: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (x, y, t, p) = (x.as_slice()?, y.as_slice()?, t.as_slice()?, p.as_slice()?);
        let records = py.detach(|| lock(&self.inner)?.apply(x, y, t, p).map_err(decode_error))?;
        records_array(py, records)
    }

    /// Counts events skipped by a seek, so that messages name positions in the whole file.
    fn skip(&self, events: u64) -> PyResult<()> {
        lock(&self.inner)?.skip(events);
        Ok(())
    }

    /// True once an event at or past ``t_end`` was seen: nothing more is wanted.
    #[getter]
    fn past_end(&self) -> PyResult<bool> {
        Ok(lock(&self.inner)?.past_end())
    }

    #[getter]
    fn width(&self) -> PyResult<u32> {
        Ok(lock(&self.inner)?.width())
    }

    #[getter]
    fn height(&self) -> PyResult<u32> {
        Ok(lock(&self.inner)?.height())
    }
}
