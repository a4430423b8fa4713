//! Events in and out: the one input type every entry point takes (packed `EVENT_DTYPE`
//! records or four engine columns, as `astw._events.prepare` lays them out) and the
//! `EVENT_DTYPE` arrays the readers and windows return.

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;

/// A chunk of events as the engine reads it in place.
#[derive(FromPyObject)]
pub(crate) enum Events<'py> {
    /// Packed `EVENT_DTYPE` records, viewed as bytes.
    Records(PyReadonlyArray1<'py, u8>),
    /// x, y (uint16), t (int64), p (uint8) columns, any strides.
    Columns(
        PyReadonlyArray1<'py, u16>,
        PyReadonlyArray1<'py, u16>,
        PyReadonlyArray1<'py, i64>,
        PyReadonlyArray1<'py, u8>,
    ),
}

/// The same events, owned by Python and kept across calls (the `partition` iterator's input).
pub(crate) enum HeldEvents {
    Records(Py<PyArray1<u8>>),
    Columns(Py<PyArray1<u16>>, Py<PyArray1<u16>>, Py<PyArray1<i64>>, Py<PyArray1<u8>>),
}

impl Events<'_> {
    pub(crate) fn hold(&self) -> HeldEvents {
        match self {
            Events::Records(records) => HeldEvents::Records(records.as_unbound().clone_ref(records.py())),
            Events::Columns(x, y, t, p) => HeldEvents::Columns(
                x.as_unbound().clone_ref(x.py()),
                y.as_unbound().clone_ref(y.py()),
                t.as_unbound().clone_ref(t.py()),
                p.as_unbound().clone_ref(p.py()),
            ),
        }
    }
}

impl HeldEvents {
    pub(crate) fn borrow<'py>(&self, py: Python<'py>) -> PyResult<Events<'py>> {
        Ok(match self {
            HeldEvents::Records(records) => Events::Records(records.bind(py).try_readonly()?),
            HeldEvents::Columns(x, y, t, p) => Events::Columns(
                x.bind(py).try_readonly()?,
                y.bind(py).try_readonly()?,
                t.bind(py).try_readonly()?,
                p.bind(py).try_readonly()?,
            ),
        })
    }
}

/// Runs `$body` with `$view` bound to the engine's view of `$events` (records or columns),
/// so that each layout gets its own monomorphized engine loop.
macro_rules! with_view {
    ($events:expr, |$view:ident| $body:expr) => {
        match $events {
            $crate::events::Events::Records(records) => {
                let $view = astw_core::RecordsView::new(records.as_slice()?).map_err($crate::errors::input_error)?;
                $body
            }
            $crate::events::Events::Columns(x, y, t, p) => {
                let $view =
                    astw_core::EventsView { x: x.as_array(), y: y.as_array(), t: t.as_array(), p: p.as_array() };
                $body
            }
        }
    };
}
pub(crate) use with_view;

static EVENT_DTYPE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `EVENT_DTYPE`: x, y uint16, t int64, p uint8, packed (13 bytes), the records of
/// `astw_core::EVENT_RECORD_SIZE`.
pub(crate) fn event_dtype(py: Python<'_>) -> PyResult<&Bound<'_, PyAny>> {
    let dtype = EVENT_DTYPE.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        let fields = vec![("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "u1")];
        Ok(py.import("numpy")?.getattr("dtype")?.call1((fields,))?.unbind())
    })?;
    Ok(dtype.bind(py))
}

/// Packed records as an `EVENT_DTYPE` array, without a copy.
pub(crate) fn records_array<'py>(py: Python<'py>, records: Vec<u8>) -> PyResult<Bound<'py, PyAny>> {
    records.into_pyarray(py).call_method1("view", (event_dtype(py)?,))
}
