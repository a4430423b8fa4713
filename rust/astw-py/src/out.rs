//! Where frames go and in which element type: `out=`, memory the caller owns (a NumPy array,
//! a tensor through DLPack, or any writable buffer, seen as a NumPy array sharing its
//! memory), the element type the frames take from it, and a stream call's frames or slots in
//! whichever element type the stream has.

use astw_core::FrameDtype;
use numpy::ndarray::Array4;
use numpy::ndarray::Dimension;
use numpy::{
    Element, IntoPyArray, PyArray, PyArray1, PyArrayMethods, PyReadwriteArray, PyUntypedArray, PyUntypedArrayMethods,
};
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
    writable(array)
}

/// `out` checked to take a window's indices: one-dimensional int64, C-contiguous and
/// writable, of any length (the window says whether it holds them all).
pub(crate) fn checked_indices<'py>(out: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let array = array(out)?;
    let name: String = array.dtype().getattr("name")?.extract()?;
    if name != "int64" {
        return Err(PyTypeError::new_err(format!("out= must be int64 for indices, got {name}")));
    }
    if array.ndim() != 1 {
        return Err(PyValueError::new_err(format!("out= must be one-dimensional, got shape {:?}", array.shape())));
    }
    Ok(writable(array)?.cast_into::<PyArray1<i64>>()?)
}

/// `array` itself once it is C-contiguous and writable.
fn writable(array: Bound<'_, PyUntypedArray>) -> PyResult<Bound<'_, PyUntypedArray>> {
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

/// `array` borrowed for writing, by NumPy's borrow rules: refused where it overlaps an array
/// this call reads (the events pushed) or one another call is writing at the same time.
pub(crate) fn borrow_for_writing<'py, T: Element, D: Dimension>(
    array: &Bound<'py, PyArray<T, D>>,
) -> PyResult<PyReadwriteArray<'py, T, D>> {
    array.try_readwrite().map_err(|_| {
        PyValueError::new_err(
            "out= overlaps an array this call reads (its events), or one another call is writing now: pass an \
             out= of its own memory, e.g. numpy.empty_like(out)",
        )
    })
}

/// `array[:frames]`, a view.
pub(crate) fn first<'py>(array: &Bound<'py, PyAny>, frames: usize) -> PyResult<Bound<'py, PyAny>> {
    array.get_item(pyo3::types::PySlice::new(array.py(), 0, frames as isize, 1))
}

/// What a call that wrote into `out` (seen as `array`) returns: `out` itself where it is a
/// NumPy array or a tensor that slices (DLPack and `__getitem__`), so that a PyTorch caller
/// gets a tensor back, else the NumPy view of its memory; its first `frames` frames as a view
/// (`None`: `out` is one frame).
pub(crate) fn written<'py>(
    out: &Bound<'py, PyAny>,
    array: &Bound<'py, PyUntypedArray>,
    frames: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let own = out.is_instance_of::<PyUntypedArray>() || (out.hasattr("__dlpack__")? && out.hasattr("__getitem__")?);
    let whole = if own { out.clone() } else { array.clone().into_any() };
    frames.map_or(Ok(whole.clone()), |frames| first(&whole, frames))
}

/// What a frames call returns: `(t_end, frames)`.
pub(crate) type FramesOut<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyAny>);

/// A stream call's new frames, in the stream's element type.
pub(crate) enum AnyFrames {
    Float32(astw_core::Frames<f32>),
    Int16(astw_core::Frames<i16>),
    Uint8(astw_core::Frames<u8>),
}

/// Slots a stream call renders into, in the stream's element type.
pub(crate) enum AnySlots<'r, 'd> {
    Float32(&'r mut astw_core::FrameSlots<'d, f32>),
    Int16(&'r mut astw_core::FrameSlots<'d, i16>),
    Uint8(&'r mut astw_core::FrameSlots<'d, u8>),
}

/// The element types frames come in, as the binding dispatches over them.
pub(crate) trait Slotted: astw_core::Cell + numpy::Element {
    fn slots<'r, 'd>(slots: &'r mut astw_core::FrameSlots<'d, Self>) -> AnySlots<'r, 'd>;
    fn frames(frames: astw_core::Frames<Self>) -> AnyFrames;
}

macro_rules! slotted {
    ($type:ty, $variant:ident) => {
        impl Slotted for $type {
            fn slots<'r, 'd>(slots: &'r mut astw_core::FrameSlots<'d, Self>) -> AnySlots<'r, 'd> {
                AnySlots::$variant(slots)
            }
            fn frames(frames: astw_core::Frames<Self>) -> AnyFrames {
                AnyFrames::$variant(frames)
            }
        }
    };
}

slotted!(f32, Float32);
slotted!(i16, Int16);
slotted!(u8, Uint8);

/// `$body` with `$name` bound to the typed slots inside `$slots`.
macro_rules! on_slots {
    ($slots:expr, $name:ident => $body:expr) => {
        match $slots {
            AnySlots::Float32($name) => $body,
            AnySlots::Int16($name) => $body,
            AnySlots::Uint8($name) => $body,
        }
    };
}

impl AnyFrames {
    pub(crate) fn take_lookback(&mut self) -> Vec<i64> {
        match self {
            AnyFrames::Float32(frames) => std::mem::take(&mut frames.lookback),
            AnyFrames::Int16(frames) => std::mem::take(&mut frames.lookback),
            AnyFrames::Uint8(frames) => std::mem::take(&mut frames.lookback),
        }
    }

    /// The frames as NumPy arrays `(t_end, frames (k, C, H, W))`.
    pub(crate) fn arrays(self, py: Python<'_>, shape: (usize, usize, usize)) -> PyResult<FramesOut<'_>> {
        fn typed<'py, C: numpy::Element>(
            py: Python<'py>,
            frames: astw_core::Frames<C>,
            (c, h, w): (usize, usize, usize),
        ) -> FramesOut<'py> {
            let data =
                Array4::from_shape_vec((frames.t_end.len(), c, h, w), frames.data).expect("frames fill (K, C, H, W)");
            (frames.t_end.into_pyarray(py), data.into_pyarray(py).into_any())
        }
        Ok(match self {
            AnyFrames::Float32(frames) => typed(py, frames, shape),
            AnyFrames::Int16(frames) => typed(py, frames, shape),
            AnyFrames::Uint8(frames) => typed(py, frames, shape),
        })
    }
}
pub(crate) use on_slots;
