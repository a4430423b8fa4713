//! Core errors as the Python exceptions a user expects, and the integer arguments every entry
//! point takes, refused with messages that name them.

use astw_core::io::DecodeError;
use astw_core::{ConfigError, FramesError, HistogramError, InputError, RepresentationError, RestoreError, TIME_LIMIT};
use pyo3::exceptions::{
    PyFileNotFoundError, PyKeyboardInterrupt, PyMemoryError, PyOSError, PyOverflowError, PyPermissionError,
    PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::PyBool;
use std::ops::RangeInclusive;

pub(crate) fn config_error(error: ConfigError) -> PyErr {
    PyValueError::new_err(error.to_string())
}

pub(crate) fn input_error(error: InputError) -> PyErr {
    match error {
        InputError::Finished | InputError::WasInterrupted => PyRuntimeError::new_err(error.to_string()),
        // Reached only where no signal handler raised (the engine was asked to stop otherwise).
        InputError::Interrupted => PyKeyboardInterrupt::new_err(error.to_string()),
        InputError::TooManyWindows { .. }
        | InputError::MaybeTooManyWindows { .. }
        | InputError::BufferGrowth { .. } => PyMemoryError::new_err(error.to_string()),
        _ => PyValueError::new_err(error.to_string()),
    }
}

/// A window's output (`what`: its indices or events) that the process has no room for.
pub(crate) fn output_error(what: &str) -> PyErr {
    PyMemoryError::new_err(format!(
        "this window's {what} cannot be allocated: the process has no room left (a memory or address-space \
         limit); keep fewer windows' outputs alive at once, or raise the limit"
    ))
}

pub(crate) fn representation_error(error: RepresentationError) -> PyErr {
    match error {
        RepresentationError::TooLarge { .. } | RepresentationError::FrameTooLarge { .. } => {
            PyMemoryError::new_err(error.to_string())
        }
        _ => PyValueError::new_err(error.to_string()),
    }
}

pub(crate) fn frames_error(error: FramesError) -> PyErr {
    match error {
        FramesError::Input(error) => input_error(error),
        FramesError::Threads { .. } => PyRuntimeError::new_err(error.to_string()),
        FramesError::Representation(error) => representation_error(error),
        _ => PyValueError::new_err(error.to_string()),
    }
}

pub(crate) fn histogram_error(error: HistogramError) -> PyErr {
    match error {
        HistogramError::Input(error) => input_error(error),
        HistogramError::TooLarge { .. } => PyMemoryError::new_err(error.to_string()),
        _ => PyValueError::new_err(error.to_string()),
    }
}

pub(crate) fn restore_error(error: RestoreError) -> PyErr {
    PyValueError::new_err(error.to_string())
}

pub(crate) fn decode_error(error: DecodeError) -> PyErr {
    match &error {
        DecodeError::Io { source, .. } => match source.kind() {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(error.to_string()),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(error.to_string()),
            _ => PyOSError::new_err(error.to_string()),
        },
        DecodeError::Interrupted { .. } => PyKeyboardInterrupt::new_err(error.to_string()),
        DecodeError::OutOfMemory { .. } => PyMemoryError::new_err(error.to_string()),
        _ => PyValueError::new_err(error.to_string()),
    }
}

fn shown(value: &Bound<'_, PyAny>) -> String {
    value.repr().map_or_else(|_| "?".to_string(), |repr| repr.to_string())
}

/// The one of `choices` that `value` is, else `refusal` of how it shows: a `ValueError` for
/// another string, a `TypeError` for anything else.
pub(crate) fn choice(
    value: &Bound<'_, PyAny>,
    choices: &[&'static str],
    refusal: impl Fn(String) -> String,
) -> PyResult<&'static str> {
    match value.extract::<String>() {
        Ok(text) => choices
            .iter()
            .find(|choice| **choice == text)
            .copied()
            .ok_or_else(|| PyValueError::new_err(refusal(format!("{text:?}")))),
        Err(_) => Err(PyTypeError::new_err(refusal(shown(value)))),
    }
}

/// An integer argument: `TypeError` for anything but an integer (bool is not one; `kind` says
/// what is expected and `hint` how to get it), `ValueError` beyond 64 bits, where PyO3's own
/// conversion would raise a bare `OverflowError` naming nothing.
pub(crate) fn integer_as(name: &str, value: &Bound<'_, PyAny>, kind: &str, hint: &str) -> PyResult<i64> {
    let refused = || PyTypeError::new_err(format!("{name} must be {kind}, got {}{hint}", shown(value)));
    if value.is_instance_of::<PyBool>() {
        return Err(refused());
    }
    value.extract::<i64>().map_err(|error| {
        if error.is_instance_of::<PyOverflowError>(value.py()) {
            PyValueError::new_err(format!("{name} must fit in 64 bits (-2^63 <= {name} < 2^63), got {}", shown(value)))
        } else {
            refused()
        }
    })
}

/// [`integer_as`] with the plain wording.
pub(crate) fn integer(name: &str, value: &Bound<'_, PyAny>) -> PyResult<i64> {
    integer_as(name, value, "an integer", "")
}

/// A whole-number argument within `allowed` (`rule` says which, in words): `TypeError` for
/// anything but an integer, `ValueError` outside.
pub(crate) fn whole_number(
    name: &str,
    value: &Bound<'_, PyAny>,
    allowed: RangeInclusive<usize>,
    rule: &str,
) -> PyResult<usize> {
    let given = integer_as(name, value, rule, "")?;
    usize::try_from(given)
        .ok()
        .filter(|number| allowed.contains(number))
        .ok_or_else(|| PyValueError::new_err(format!("{name} must be {rule}, got {given}")))
}

/// A real-number argument: `TypeError` for anything else (bool and str included, which
/// `float()` would take).
pub(crate) fn real(name: &str, value: &Bound<'_, PyAny>) -> PyResult<f64> {
    let refused = || PyTypeError::new_err(format!("{name} must be a real number, got {}", shown(value)));
    if value.is_instance_of::<pyo3::types::PyBool>() || value.is_instance_of::<pyo3::types::PyString>() {
        return Err(refused());
    }
    value.extract::<f64>().map_err(|_| refused())
}

/// A sensor's `width` or `height` (named `name`), by the engine's rule
/// ([`astw_core::SENSOR_SIDE`]).
pub(crate) fn pixels(name: &str, value: &Bound<'_, PyAny>) -> PyResult<u32> {
    let given = integer_as(name, value, "an integer number of pixels", "")?;
    astw_core::sensor_side(given)
        .ok_or_else(|| PyValueError::new_err(format!("{name} {}, got {given}", astw_core::SENSOR_SIDE)))
}

/// A count argument (events a step or a chunk takes): a whole number from 1.
pub(crate) fn count(name: &str, value: &Bound<'_, PyAny>) -> PyResult<usize> {
    whole_number(name, value, 1..=usize::MAX, "a whole number >= 1")
}

/// A count of worker processes (`workers=`, `--workers`, named `name`): a whole number
/// from 1 to the engine's most threads ([`astw_core::MOST_THREADS`]), since each process
/// starts before any work and past that they only contend for the cores.
#[pyfunction]
#[pyo3(name = "_workers")]
pub(crate) fn workers_argument(name: &str, value: &Bound<'_, PyAny>) -> PyResult<usize> {
    let rule = format!("a whole number from 1 to {}", astw_core::MOST_THREADS);
    whole_number(name, value, 1..=astw_core::MOST_THREADS, &rule)
}

/// [`count`], for arguments checked in Python (a stream's `chunk_events`).
#[pyfunction]
#[pyo3(name = "_count")]
pub(crate) fn count_argument(name: &str, value: &Bound<'_, PyAny>) -> PyResult<usize> {
    count(name, value)
}

/// A timestamp argument: an integer within the engine's ±2^62.
pub(crate) fn time(name: &str, value: &Bound<'_, PyAny>) -> PyResult<i64> {
    let outside = || PyValueError::new_err(format!("{name} must lie in -2^62 ..= 2^62, got {}", shown(value)));
    match integer_as(name, value, "an integer timestamp", "; for seconds use int(t * 1e6)") {
        Ok(t) if (-TIME_LIMIT..=TIME_LIMIT).contains(&t) => Ok(t),
        Ok(_) => Err(outside()),
        Err(error) if error.is_instance_of::<PyValueError>(value.py()) => Err(outside()),
        Err(error) => Err(error),
    }
}

/// An optional timestamp argument (`None` passes).
pub(crate) fn optional_time(name: &str, value: Option<&Bound<'_, PyAny>>) -> PyResult<Option<i64>> {
    value.filter(|value| !value.is_none()).map(|value| time(name, value)).transpose()
}

/// A thread count: `None` for one per core (0 to the engine), else a whole number from 1 to
/// the engine's most (`astw_core::MOST_THREADS`, the bound of `threads_for`), refused here
/// before any work starts.
pub(crate) fn threads(value: Option<&Bound<'_, PyAny>>) -> PyResult<usize> {
    let rule = format!("a whole number from 1 to {} (or None for one per core)", astw_core::MOST_THREADS);
    let Some(value) = value.filter(|value| !value.is_none()) else { return Ok(0) };
    whole_number("threads", value, 1..=astw_core::MOST_THREADS, &rule)
}

/// The engine's integer rule for arguments checked in Python (reader options): the value as
/// an int, or the error [`integer_as`] gives.
#[pyfunction]
#[pyo3(name = "_integer", signature = (name, value, kind="an integer", hint=""))]
pub(crate) fn integer_argument(name: &str, value: &Bound<'_, PyAny>, kind: &str, hint: &str) -> PyResult<i64> {
    integer_as(name, value, kind, hint)
}

/// The engine's rule for `threads=` arguments, for callers that check them before the call
/// that uses them (a Tonic transform, when its dataset is built).
#[pyfunction]
#[pyo3(name = "_threads", signature = (threads=None))]
pub(crate) fn threads_argument(threads: Option<&Bound<'_, PyAny>>) -> PyResult<usize> {
    self::threads(threads)
}

/// [`pixels`], for arguments checked in Python (a generated scene's sensor).
#[pyfunction]
#[pyo3(name = "_pixels")]
pub(crate) fn pixels_argument(name: &str, value: &Bound<'_, PyAny>) -> PyResult<u32> {
    pixels(name, value)
}

/// [`real`], for arguments checked in Python (a generated scene's rates).
#[pyfunction]
#[pyo3(name = "_real")]
pub(crate) fn real_argument(name: &str, value: &Bound<'_, PyAny>) -> PyResult<f64> {
    real(name, value)
}

/// [`time`], for arguments checked in Python (a generated scene's times).
#[pyfunction]
#[pyo3(name = "_time")]
pub(crate) fn time_argument(name: &str, value: &Bound<'_, PyAny>) -> PyResult<i64> {
    time(name, value)
}
