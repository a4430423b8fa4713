//! Decoders of event files, in bounded chunks: Prophesee DAT ("2D" events of Gen1 and
//! N-CARS), EVT 2.0 and EVT 3.0 `.raw` (Metavision cameras). Output is packed `EVENT_DTYPE`
//! records, ready to be viewed as a NumPy structured array.

mod container;
mod dat;
mod evt2;
mod evt3;
mod header;
mod policy;
mod reader;

pub use container::{detect, Container};
pub use header::{parse_header, Format, Header};
pub use policy::ColumnPolicy;
pub(crate) use reader::Records;
pub use reader::{Monotonic, Reader, ReaderOptions, SEEK_MARGIN};

use thiserror::Error;

/// The formats `astw.read` and `astw.stream` take for `format=`.
pub const FORMATS: [&str; 6] = ["dat", "evt2", "evt3", "hdf5", "aedat4", "npy"];

use crate::events::write_record;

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
    #[error("{path}: timestamp {t} of event {index} is below the previous {previous}; the file is out of order: pass monotonic=\"clamp\" to clamp to the running maximum")]
    OutOfOrderEvent { path: String, index: u64, t: i64, previous: i64 },
    #[error("{path}: event {index} at x={x}, y={y} lies outside the {width} x {height} sensor")]
    OutsideSensor { path: String, index: u64, x: i64, y: i64, width: u32, height: u32 },
    #[error("{path}: the sensor size is not in the file; give {missing}{hint}")]
    UnknownGeometry { path: String, missing: String, hint: String },
    #[error("{path}: unknown event file format: {reason}; pass format= one of {}", FORMATS.join(", "))]
    UnknownFormat { path: String, reason: String },
    #[error(
        "{path}: its header names {named} events, which astw does not decode (of Prophesee's formats it \
         reads DAT, EVT 2.0 and EVT 3.0); convert the recording to one of those first"
    )]
    UnsupportedFormat { path: String, named: String },
    /// Not a regular file (`why`: a folder, a pipe, ..., and what to do): a recording's first
    /// bytes are read more than once, and reads seek, which a pipe or a device cannot give.
    #[error("{path}: {why}")]
    NotAFile { path: String, why: &'static str },
    /// An event file of a format astw does not read, known by its first bytes.
    #[error("{path}: {what}")]
    Unread { path: String, what: &'static str },
    /// A `format=` the file itself contradicts (`said`: how, "its header says ...").
    #[error("{path}: {said}, not format=\"{asked}\"; drop format= to read it as the file says")]
    FormatConflict { path: String, said: String, asked: &'static str },
    #[error(
        "{path}: its events took more than {bytes} bytes, and this process cannot allocate more: \
         read it a chunk at a time, astw.stream(path, chunk_events=...)"
    )]
    OutOfMemory { path: String, bytes: usize },
    /// A whole-file read stopped because its caller asked ([`crate::interrupt`]); the reader
    /// is left part-way through the file.
    #[error("{path}: reading was interrupted")]
    Interrupted { path: String },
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
    /// Keep `t_lo <= t < t_hi` (`i64::MIN` and no end when no time range is asked for: an
    /// end of `i64::MAX` still leaves out events at `i64::MAX`).
    pub t_lo: i64,
    pub t_hi: Option<i64>,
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
    /// Checks a batch of decoded events in order and stores the kept ones: outside the sensor
    /// or out of order (unless clamped) is an error at that event's word; below the range is
    /// skipped; the first at or past its end stops the batch and sets `past_end`. The loop
    /// keeps the sink's state in locals, which the per-event stores cannot clobber.
    fn take(&mut self, batch: &[Raw], offset: u64) -> Result<(), (u64, EmitError)> {
        let Some(out) = self.records.spare(batch.len()) else {
            self.overflow = true;
            return Ok(());
        };
        if self.t_lo == i64::MIN && self.t_hi.is_none() {
            // The common case: no time range. Store every event, checking branch-free that all
            // lie inside the sensor and in order; only if one does not, the exact loop below
            // runs and overwrites these stores.
            let (mut bad, mut previous) = (false, self.last_t);
            for (raw, record) in batch.iter().zip(out.chunks_exact_mut(crate::EVENT_RECORD_SIZE)) {
                bad |= (raw.x >= self.width) | (raw.y >= self.height) | (raw.t < previous);
                previous = raw.t;
                write_record(record, raw.x as u16, raw.y as u16, raw.t, raw.p);
            }
            if !bad {
                self.last_t = previous;
                self.decoded += batch.len() as u64;
                self.records.commit(batch.len());
                self.emitted += batch.len();
                return Ok(());
            }
        }
        let (mut last_t, mut decoded, mut kept) = (self.last_t, self.decoded, 0);
        let mut result = Ok(());
        for raw in batch {
            if raw.x >= self.width || raw.y >= self.height {
                result = Err((offset + u64::from(raw.at), EmitError::Outside { x: raw.x, y: raw.y }));
                break;
            }
            let index = decoded;
            decoded += 1;
            let t = if raw.t >= last_t {
                raw.t
            } else if self.monotonic == Monotonic::Clamp {
                last_t
            } else {
                result = Err((offset + u64::from(raw.at), EmitError::OutOfOrder { index, t: raw.t, previous: last_t }));
                break;
            };
            last_t = t;
            if t < self.t_lo {
                continue;
            }
            if self.t_hi.is_some_and(|t_hi| t >= t_hi) {
                self.past_end = true;
                break;
            }
            let record = &mut out[kept * crate::EVENT_RECORD_SIZE..][..crate::EVENT_RECORD_SIZE];
            write_record(record, raw.x as u16, raw.y as u16, t, raw.p);
            kept += 1;
        }
        (self.last_t, self.decoded) = (last_t, decoded);
        self.records.commit(kept);
        self.emitted += kept;
        result
    }
}

/// One decoded event before the sensor and time checks, with its word's byte position in
/// the bytes being decoded (at most the reader's 1 MiB buffer).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Raw {
    pub t: i64,
    pub x: u32,
    pub y: u32,
    pub at: u32,
    pub p: u8,
}

/// Events a decoder collects on the stack before the sink takes them together.
pub(crate) const BATCH: usize = 256;

/// A decoder's output side. The decoder's word loop only decodes into a local batch of
/// [`BATCH`] events (its length in a register); the sink's checks and stores then run a
/// batch at a time in a tight loop of their own ([`Sink::take`]).
pub(crate) struct Batcher<'s, 'a, R: Records> {
    sink: &'s mut Sink<'a, R>,
    offset: u64,
    wanted: usize,
    /// The most events one word can produce.
    per_word: usize,
    /// Take the batch once it holds this many: never more than `wanted` still needs, and
    /// always room left for one more word's events.
    pub limit: usize,
}

impl<'s, 'a, R: Records> Batcher<'s, 'a, R> {
    /// For bytes starting at file position `offset`; decoding should stop once the sink has
    /// `wanted` events (a word of `per_word` events may add up to `per_word - 1` more).
    pub fn new(sink: &'s mut Sink<'a, R>, offset: u64, wanted: usize, per_word: usize) -> Self {
        let mut batcher = Batcher { sink, offset, wanted, per_word, limit: 1 };
        batcher.set_limit();
        batcher
    }

    fn set_limit(&mut self) {
        self.limit = self.wanted.saturating_sub(self.sink.emitted).clamp(1, BATCH + 1 - self.per_word);
    }

    /// Hands `batch` to the sink (the caller then empties it); true when decoding should stop:
    /// enough events, or past the time range.
    #[inline(never)]
    pub fn take(&mut self, batch: &[Raw]) -> Result<bool, (u64, EmitError)> {
        self.sink.take(batch, self.offset)?;
        self.set_limit();
        Ok(self.sink.emitted >= self.wanted || self.sink.past_end)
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
