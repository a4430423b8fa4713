//! The element types frames are delivered in: float32 as rendered, or narrowed to int16 or
//! uint8 (RVT stores uint8), each value rounded to the nearest integer (ties away from zero)
//! and saturated at the type's range.

use thiserror::Error;

/// A frame element type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameDtype {
    Float32,
    Int16,
    Uint8,
}

/// A dtype name no frame is delivered in.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("dtype must be \"float32\", \"int16\" or \"uint8\" (saturating), got {0:?}")]
pub struct DtypeError(pub String);

impl FrameDtype {
    /// `"float32"`, `"int16"` or `"uint8"` (NumPy's names).
    ///
    /// ```
    /// assert_eq!(astw_core::FrameDtype::parse("uint8"), Ok(astw_core::FrameDtype::Uint8));
    /// ```
    pub fn parse(name: &str) -> Result<Self, DtypeError> {
        match name {
            "float32" | "f4" => Ok(FrameDtype::Float32),
            "int16" | "i2" => Ok(FrameDtype::Int16),
            "uint8" | "u1" => Ok(FrameDtype::Uint8),
            other => Err(DtypeError(other.to_string())),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FrameDtype::Float32 => "float32",
            FrameDtype::Int16 => "int16",
            FrameDtype::Uint8 => "uint8",
        }
    }

    /// Bytes of one element.
    pub fn size(self) -> usize {
        match self {
            FrameDtype::Float32 => 4,
            FrameDtype::Int16 => 2,
            FrameDtype::Uint8 => 1,
        }
    }
}

/// `values` rounded and saturated into `out` (equal lengths).
///
/// ```
/// let mut out = [0u8; 4];
/// astw_core::narrow_u8(&[-3.0, 2.5, 254.6, 1e9], &mut out);
/// assert_eq!(out, [0, 3, 255, 255]);
/// ```
pub fn narrow_u8(values: &[f32], out: &mut [u8]) {
    assert_eq!(values.len(), out.len(), "one output per value");
    // `as` saturates float-to-int casts (and sends NaN to 0).
    out.iter_mut().zip(values).for_each(|(out, &value)| *out = value.round() as u8);
}

/// [`narrow_u8`] into int16.
///
/// ```
/// let mut out = [0i16; 3];
/// astw_core::narrow_i16(&[-1e6, -2.5, 40_000.0], &mut out);
/// assert_eq!(out, [-32768, -3, 32767]);
/// ```
pub fn narrow_i16(values: &[f32], out: &mut [i16]) {
    assert_eq!(values.len(), out.len(), "one output per value");
    out.iter_mut().zip(values).for_each(|(out, &value)| *out = value.round() as i16);
}
