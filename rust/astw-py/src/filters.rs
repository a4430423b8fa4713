//! `astw.filters`: the core's event filters over a live stream, behind a mutex.

use std::sync::Mutex;

use astw_core::{BackgroundActivity, Filter, FilterError, Filtered, HotPixels, Refractory};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::{PyMemoryError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::errors::{input_error, integer, pixels, real, whole_number};
use crate::events::{with_view, Events};
use crate::partition::refuse_pickling;
use crate::shared::lock;

/// One of the core's filters.
enum Any {
    Refractory(Refractory),
    BackgroundActivity(BackgroundActivity),
    HotPixels(HotPixels),
}

impl Filter for Any {
    #[inline]
    fn keep(&mut self, x: u16, y: u16, t: i64) -> bool {
        match self {
            Any::Refractory(filter) => filter.keep(x, y, t),
            Any::BackgroundActivity(filter) => filter.keep(x, y, t),
            Any::HotPixels(filter) => filter.keep(x, y, t),
        }
    }
}

fn filter_error(error: FilterError) -> PyErr {
    match error {
        FilterError::Parameter { .. } => PyValueError::new_err(error.to_string()),
        FilterError::TooLarge { .. } => PyMemoryError::new_err(error.to_string()),
    }
}

/// An event filter over a stream of chunks (see ``astw.filters``).
#[pyclass(module = "astw._astw", frozen, name = "EventFilter")]
pub(crate) struct EventFilter {
    inner: Mutex<Filtered<Any>>,
    name: &'static str,
}

fn made(filter: Result<Any, FilterError>, width: u32, height: u32, name: &'static str) -> PyResult<EventFilter> {
    Ok(EventFilter { inner: Mutex::new(Filtered::new(filter.map_err(filter_error)?, width, height)), name })
}

#[pymethods]
impl EventFilter {
    #[classmethod]
    fn refractory(
        _class: &Bound<'_, PyType>,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        period: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let (width, height) = (pixels("width", width)?, pixels("height", height)?);
        made(
            Refractory::new(width, height, integer("period", period)?).map(Any::Refractory),
            width,
            height,
            "Refractory",
        )
    }

    #[classmethod]
    fn background_activity(
        _class: &Bound<'_, PyType>,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        window: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let (width, height) = (pixels("width", width)?, pixels("height", height)?);
        let filter = BackgroundActivity::new(width, height, integer("window", window)?).map(Any::BackgroundActivity);
        made(filter, width, height, "BackgroundActivity")
    }

    #[classmethod]
    fn hot_pixels(
        _class: &Bound<'_, PyType>,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        period: &Bound<'_, PyAny>,
        factor: &Bound<'_, PyAny>,
        min_events: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let (width, height) = (pixels("width", width)?, pixels("height", height)?);
        let (period, factor) = (integer("period", period)?, real("factor", factor)?);
        let min_events =
            whole_number("min_events", min_events, 1..=u32::MAX as usize, "a whole number from 1 to 2^32 - 1")?;
        let filter = HotPixels::new(width, height, period, factor, min_events as u32).map(Any::HotPixels);
        made(filter, width, height, "HotPixels")
    }

    /// The positions of the kept events of a chunk (as ``astw._events.prepare`` lays it out),
    /// int64 ascending. A refused chunk changes nothing.
    fn kept<'py>(&self, py: Python<'py>, events: Events<'py>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let kept = with_view!(&events, |view| py.detach(|| lock(&self.inner)?.apply(&view).map_err(input_error)))?;
        Ok(kept.into_iter().map(i64::from).collect::<Vec<_>>().into_pyarray(py))
    }

    /// ``(N, 2)`` uint16 ``(x, y)`` of the pixels whose events were dropped as hot, row-major
    /// (empty for the other filters).
    #[getter]
    fn dropped_pixels<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<u16>>> {
        let pixels = match &lock(&self.inner)?.filter {
            Any::HotPixels(filter) => filter.dropped_pixels(),
            _ => Vec::new(),
        };
        let flat: Vec<u16> = pixels.iter().flat_map(|&(x, y)| [x, y]).collect();
        Ok(Array2::from_shape_vec((pixels.len(), 2), flat).expect("two per pixel").into_pyarray(py))
    }

    fn __reduce__(&self) -> PyResult<()> {
        Err(refuse_pickling(self.name))
    }
}
