//! Decoders of event files, in bounded chunks: Prophesee DAT ("2D" events of Gen1 and
//! N-CARS), EVT 2.0 and EVT 3.0 `.raw` (Metavision cameras). Output is packed `EVENT_DTYPE`
//! records, ready to be viewed as a NumPy structured array.

mod dat;
mod evt2;
mod evt3;
mod header;
mod reader;

pub use header::{parse_header, Format, Header};
pub(crate) use reader::Records;
pub use reader::{Monotonic, Reader, ReaderOptions};

use thiserror::Error;

/// Why a file could not be decoded; `offset` is the byte position in the file.
#[derive(Debug, Error)]
pub enum DecodeError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {message} at byte {offset}")]
    Corrupt { path: String, offset: u64, message: String },
    #[error(
        "{path}: timestamp {t} of event {index} (byte {offset}) is below the previous {previous}; \
         the file is out of order: pass monotonic=\"clamp\" to clamp to the running maximum"
    )]
    OutOfOrder { path: String, index: u64, offset: u64, t: i64, previous: i64 },
    #[error("{path}: the sensor size is not in the file; give width= and height= (the header says: {hint})")]
    UnknownGeometry { path: String, hint: String },
    #[error("{path}: unknown format: {reason}; pass format=\"dat\", \"evt2\" or \"evt3\"")]
    UnknownFormat { path: String, reason: String },
}

/// Where decoded events go: checked against the sensor and the time policy, filtered by the
/// time range, appended as packed records to `records`.
#[derive(Debug)]
pub(crate) struct Sink<'a, R: Records> {
    pub records: &'a mut R,
    pub width: u32,
    pub height: u32,
    /// The previous event's timestamp (`i64::MIN` before the first).
    pub last_t: i64,
    pub monotonic: Monotonic,
    /// Keep `t_lo <= t < t_hi` (the whole `i64` range when no time range is asked for).
    pub t_lo: i64,
    pub t_hi: i64,
    /// Events decoded so far in the file (before range filtering), for error messages.
    pub decoded: u64,
    /// Set once an event at or past `t_hi` was seen: nothing more is wanted.
    pub past_end: bool,
    pub emitted: usize,
    /// A fixed output ran full (it cannot, being sized for the most events a file can hold).
    pub overflow: bool,
}

/// A problem found while emitting one event; the decoder adds the path and the offset.
#[derive(Debug)]
pub(crate) enum EmitError {
    Outside { x: u32, y: u32 },
    OutOfOrder { index: u64, t: i64, previous: i64 },
}

impl<R: Records> Sink<'_, R> {
    #[inline(always)]
    pub fn emit(&mut self, x: u32, y: u32, t: i64, p: u8) -> Result<(), EmitError> {
        if x >= self.width || y >= self.height {
            return Err(EmitError::Outside { x, y });
        }
        let index = self.decoded;
        self.decoded += 1;
        let t = if t < self.last_t {
            match self.monotonic {
                Monotonic::Error => return Err(EmitError::OutOfOrder { index, t, previous: self.last_t }),
                Monotonic::Clamp => self.last_t,
            }
        } else {
            t
        };
        self.last_t = t;
        if t < self.t_lo {
            return Ok(());
        }
        if t >= self.t_hi {
            self.past_end = true;
            return Ok(());
        }
        let mut record = [0u8; crate::EVENT_RECORD_SIZE];
        record[0..2].copy_from_slice(&(x as u16).to_le_bytes());
        record[2..4].copy_from_slice(&(y as u16).to_le_bytes());
        record[4..12].copy_from_slice(&t.to_le_bytes());
        record[12] = p;
        self.overflow |= !self.records.push(&record);
        self.emitted += 1;
        Ok(())
    }
}

impl EmitError {
    pub(crate) fn into_decode(self, path: &str, offset: u64, width: u32, height: u32) -> DecodeError {
        match self {
            EmitError::Outside { x, y } => DecodeError::Corrupt {
                path: path.to_string(),
                offset,
                message: format!("event at x={x}, y={y} lies outside the {width} x {height} sensor"),
            },
            EmitError::OutOfOrder { index, t, previous } => {
                DecodeError::OutOfOrder { path: path.to_string(), index, offset, t, previous }
            }
        }
    }
}

/// A format's word-by-word decoder state; `decode` consumes whole words from `bytes` (whose
/// first byte is at file position `offset`) and returns how many bytes it used. It stops early
/// once `sink` has `wanted` events or is past the time range.
pub(crate) trait Decode {
    fn decode<R: Records>(
        &mut self,
        bytes: &[u8],
        offset: u64,
        sink: &mut Sink<'_, R>,
        wanted: usize,
    ) -> Result<usize, (u64, EmitError)>;
    /// Bytes per word: a file must end on a word boundary.
    fn word(&self) -> usize;
}
