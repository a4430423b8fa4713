//! `out=`: frames written into memory the caller owns (a NumPy array, a tensor through
//! DLPack, or any writable buffer, seen as a NumPy array sharing its memory), and the element
//! type the frames take from it.

use astw_core::FrameDtype;
use numpy::{PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// Runs `$body` with `$cell` the Rust element type of `$dtype`.
macro_rules! with_cell {
    ($dtype:expr, $cell:ident => $body:expr) => {
        match $dtype {
            astw_core::FrameDtype::Float32 => {
                type $cell = f32;
                $body
            }
            astw_core::FrameDtype::Int16 => {
                type $cell = i16;
                $body
            }
            astw_core::FrameDtype::Uint8 => {
                type $cell = u8;
                $body
            }
        }
    };
}
pub(crate) use with_cell;

/// The frames' element type: `dtype=` if given, else `out=`'s, else float32; both given must
/// agree.
pub(crate) fn frame_dtype(dtype: Option<&Bound<'_, PyAny>>, out: Option<&Bound<'_, PyAny>>) -> PyResult<FrameDtype> {
    let given = dtype.filter(|dtype| !dtype.is_none()).map(|dtype| crate::frames::dtype(Some(dtype))).transpose()?;
    let Some(out) = out else { return Ok(given.unwrap_or(FrameDtype::Float32)) };
    let name: String = array(out)?.dtype().getattr("name")?.extract()?;
    let of_out = FrameDtype::parse(&name)
        .map_err(|_| PyTypeError::new_err(format!("out= must be float32, int16 or uint8, got {name}")))?;
    match given {
        Some(given) if given != of_out => Err(PyValueError::new_err(format!(
            "out= is {name} but dtype={:?}: pass an out= of dtype {} or leave dtype out",
            given.name(),
            given.name()
        ))),
        _ => Ok(of_out),
    }
}

/// `out` as a NumPy array sharing its memory: itself, `numpy.from_dlpack(out)` (a PyTorch
/// tensor, pinned or not), or a view of its buffer; never a copy, which would take the frames
/// silently.
fn array<'py>(out: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(array) = out.cast::<PyUntypedArray>() {
        return Ok(array.clone());
    }
    let numpy = out.py().import("numpy")?;
    let shared = match out.hasattr("__dlpack__")? {
        true => numpy.getattr("from_dlpack")?.call1((out,)),
        false => pyo3::types::PyMemoryView::from(out).and_then(|view| numpy.getattr("asarray")?.call1((view,))),
    };
    let refused = || PyTypeError::new_err("out= must be a NumPy array, a tensor (DLPack) or a writable buffer");
    shared.map_err(|_| refused())?.cast_into::<PyUntypedArray>().map_err(|_| refused())
}

/// `out` checked to hold frames of `frame` = `(C, H, W)` in `dtype`: `(K, C, H, W)` with
/// `K >= frames` (or `(C, H, W)` itself when `frames` is `None`), C-contiguous and writable.
pub(crate) fn checked<'py>(
    out: &Bound<'py, PyAny>,
    frame: (usize, usize, usize),
    frames: Option<usize>,
) -> PyResult<Bound<'py, PyUntypedArray>> {
    let array = array(out)?;
    let (c, h, w) = frame;
    let shape = array.shape();
    let fits = match (frames, shape) {
        (Some(needed), &[k, sc, sh, sw]) => k >= needed && (sc, sh, sw) == frame,
        (None, &[sc, sh, sw]) => (sc, sh, sw) == frame,
        _ => false,
    };
    if !fits {
        let wanted = match frames {
            Some(needed) => format!("(K, {c}, {h}, {w}) with K >= {needed}"),
            None => format!("({c}, {h}, {w})"),
        };
        return Err(PyValueError::new_err(format!("out= must have shape {wanted}, got {shape:?}")));
    }
    if !array.is_c_contiguous() {
        return Err(PyValueError::new_err(
            "out= must be C-contiguous: pass numpy.ascontiguousarray(out), or a tensor's .contiguous()",
        ));
    }
    if !array.getattr("flags")?.getattr("writeable")?.extract::<bool>()? {
        return Err(PyValueError::new_err("out= must be writable; it is a read-only array"));
    }
    Ok(array)
}

/// `array[:frames]`, a view.
pub(crate) fn first<'py>(array: &Bound<'py, PyUntypedArray>, frames: usize) -> PyResult<Bound<'py, PyAny>> {
    array.get_item(pyo3::types::PySlice::new(array.py(), 0, frames as isize, 1))
}
