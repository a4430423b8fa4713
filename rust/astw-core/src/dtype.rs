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

/// An element frames are rendered into: float32 as computed, or int16/uint8 holding each
/// value rounded to the nearest integer (ties away from zero) and saturated, exactly what
/// rendering in float32 and narrowing ([`narrow_u8`]) gives: counts and clipped counts are
/// integers (exact in float32 below 2^24, far past either integer type's range), and every
/// other value is stored once (voxel cells add zero on later visits).
pub trait Cell: Copy + Default + PartialEq + Send + Sync + std::fmt::Debug + 'static {
    const DTYPE: FrameDtype;
    /// One more event.
    fn increment(&mut self);
    /// One more event, at most `cutoff`.
    fn increment_to(&mut self, cutoff: f32);
    fn store(&mut self, value: f32);
    /// `self + value`, computed in float32.
    fn add(&mut self, value: f32);
}

impl Cell for f32 {
    const DTYPE: FrameDtype = FrameDtype::Float32;
    #[inline]
    fn increment(&mut self) {
        *self += 1.0;
    }
    #[inline]
    fn increment_to(&mut self, cutoff: f32) {
        *self = (*self + 1.0).min(cutoff);
    }
    #[inline]
    fn store(&mut self, value: f32) {
        *self = value;
    }
    #[inline]
    fn add(&mut self, value: f32) {
        *self += value;
    }
}

macro_rules! integer_cell {
    ($type:ty, $dtype:expr) => {
        impl Cell for $type {
            const DTYPE: FrameDtype = $dtype;
            #[inline]
            fn increment(&mut self) {
                *self = self.saturating_add(1);
            }
            #[inline]
            fn increment_to(&mut self, cutoff: f32) {
                self.store((f32::from(*self) + 1.0).min(cutoff));
            }
            #[inline]
            fn store(&mut self, value: f32) {
                // `as` saturates float-to-int casts (and sends NaN to 0).
                *self = value.round() as $type;
            }
            #[inline]
            fn add(&mut self, value: f32) {
                self.store(f32::from(*self) + value);
            }
        }
    };
}

integer_cell!(i16, FrameDtype::Int16);
integer_cell!(u8, FrameDtype::Uint8);

/// `values` rounded and saturated into `out` (equal lengths).
///
/// ```
/// let mut out = [0u8; 4];
/// astw_core::narrow_u8(&[-3.0, 2.5, 254.6, 1e9], &mut out);
/// assert_eq!(out, [0, 3, 255, 255]);
/// ```
pub fn narrow_u8(values: &[f32], out: &mut [u8]) {
    assert_eq!(values.len(), out.len(), "one output per value");
    out.iter_mut().zip(values).for_each(|(out, &value)| out.store(value));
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
    out.iter_mut().zip(values).for_each(|(out, &value)| out.store(value));
}
