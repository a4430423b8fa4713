//! A file read in bounded chunks: header, format, geometry, then events chunk by chunk with
//! flat memory whatever the file's size.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::dat::{Dat, RECORD};
use super::evt2::Evt2;
use super::evt3::Evt3;
use super::{parse_header, Container, Decode, DecodeError, EmitError, Format, Header, Sink};

/// What to do with a timestamp below the one before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Monotonic {
    /// Refuse the file, naming the event and its byte offset.
    #[default]
    Error,
    /// Use the running maximum (as RVT's preprocessing does).
    Clamp,
}

#[derive(Debug, Clone, Default)]
pub struct ReaderOptions {
    pub format: Option<Format>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub monotonic: Monotonic,
    /// Keep events with `t_start <= t < t_end`.
    pub t_start: Option<i64>,
    pub t_end: Option<i64>,
}

/// Bytes read from the file at a time.
const READ: usize = 1 << 20;
/// A header larger than this is not a header.
const MAX_HEADER: usize = 1 << 20;

pub struct Reader {
    path: String,
    file: File,
    header: Header,
    format: Format,
    width: u32,
    height: u32,
    options: ReaderOptions,
    decoder: Decoder,
    /// Bytes read from the file; `buffer[pos..end]` are not decoded yet.
    buffer: Vec<u8>,
    pos: usize,
    end: usize,
    /// File position of `buffer[pos]`.
    start: u64,
    eof: bool,
    last_t: i64,
    decoded: u64,
    done: bool,
    /// Set where an output could not grow: the bytes it held. Every later read is refused
    /// alike, since the events of that read were decoded and lost.
    exhausted: Option<usize>,
}

impl std::fmt::Debug for Reader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reader").field("path", &self.path).field("format", &self.format).finish()
    }
}

impl Reader {
    /// Opens `path`, reads its header and positions at the first wanted event.
    pub fn open(file_path: impl AsRef<Path>, options: ReaderOptions) -> Result<Self, DecodeError> {
        let file_path = file_path.as_ref();
        // Messages name the file as text; the file itself is opened by its own bytes.
        let shown = file_path.to_string_lossy();
        let path: &str = &shown;
        let io = |source| DecodeError::Io { path: path.to_string(), source };
        let corrupt = |offset: u64, message: String| DecodeError::Corrupt { path: path.to_string(), offset, message };
        let mut file = super::container::open(file_path, path)?;
        let mut head = Vec::new();
        (&mut file).take(MAX_HEADER as u64).read_to_end(&mut head).map_err(io)?;
        // Bytes that make the file another container, or a format astw does not read, are not
        // decoded as the Prophesee format asked for: they would give wrong events, not an error.
        match (super::container::by_first_bytes(&head), options.format) {
            (Some(Err(what)), _) => return Err(DecodeError::Unread { path: path.to_string(), what }),
            (Some(Ok(other)), Some(asked)) if other != Container::Prophesee => {
                let said = format!("its first bytes make it {}", other.title());
                return Err(DecodeError::FormatConflict { path: path.to_string(), said, asked: asked.name() });
            }
            _ => {}
        }
        let mut header = parse_header(&head, path)?;
        let extension = file_path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        // A format= for a file whose header names its format may only agree with it: read
        // as another format, its bytes give wrong events rather than an error.
        let format = match (options.format, header.format, header.unsupported.take()) {
            (Some(asked), Some(stated), _) if asked != stated => {
                let said = format!("its header says its events are {}", stated.title());
                return Err(DecodeError::FormatConflict { path: path.to_string(), said, asked: asked.name() });
            }
            (_, None, Some(named)) => return Err(DecodeError::UnsupportedFormat { path: path.to_string(), named }),
            (Some(format), _, _) | (None, Some(format), _) => format,
            (None, None, None) if extension == "dat" => Format::Dat,
            (None, None, None) => {
                return Err(DecodeError::UnknownFormat {
                    path: path.to_string(),
                    reason: "the header has no '% evt' line and the extension says nothing".into(),
                })
            }
        };
        if format == Format::Dat {
            // Two bytes after the text header: event type and event size.
            let at = header.data_offset as usize;
            let Some(&[kind, size]) = head.get(at..at + 2).map(|b| <&[u8; 2]>::try_from(b).unwrap()) else {
                return Err(corrupt(header.data_offset, "truncated DAT header (no event type and size)".into()));
            };
            if size as usize != RECORD || !(kind == 0 || kind == 12) {
                return Err(corrupt(
                    header.data_offset,
                    format!("unsupported DAT events (type {kind}, size {size}); only 8-byte 2D/CD events are read"),
                ));
            }
            header.data_offset += 2;
        }
        let (width, height) = geometry(path, &header, &options)?;
        let decoder = match format {
            Format::Dat => Decoder::Dat(Dat::default()),
            Format::Evt2 => Decoder::Evt2(Evt2::default()),
            Format::Evt3 => Decoder::Evt3(Evt3::default()),
        };
        let mut start = header.data_offset;
        // A clamped file is out of order by its reader's own account, where a bisection could
        // land past events of the range: it is read from the start.
        if format == Format::Dat && options.monotonic == Monotonic::Error {
            if let Some(t_start) = options.t_start {
                start = seek_dat(&mut file, header.data_offset, t_start).map_err(io)?;
            }
        }
        file.seek(SeekFrom::Start(start)).map_err(io)?;
        // Events are counted from the file's first, for error messages, across a seek too.
        let skipped = match format {
            Format::Dat => (start - header.data_offset) / RECORD as u64,
            _ => 0,
        };
        Ok(Reader {
            path: path.to_string(),
            file,
            header,
            format,
            width,
            height,
            options,
            decoder,
            buffer: Vec::new(),
            pos: 0,
            end: 0,
            start,
            eof: false,
            last_t: i64::MIN,
            decoded: skipped,
            done: false,
            exhausted: None,
        })
    }

    pub fn header(&self) -> &Header {
        &self.header
    }

    pub fn format(&self) -> Format {
        self.format
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The next events as packed `EVENT_DTYPE` records: about `max_events` (a vector word may
    /// add up to 11 more), fewer at the end, none once the file (or the time range) is done.
    pub fn next_chunk(&mut self, max_events: usize) -> Result<Vec<u8>, DecodeError> {
        let mut records = Vec::new();
        // Only a start: where it cannot be had, the records grow as they come.
        let _ = records.try_reserve_exact(max_events.min(1 << 22) * crate::EVENT_RECORD_SIZE);
        let mut growing = Growing::new(&mut records);
        let decoded = self.decode_into(&mut growing, max_events);
        self.finished(growing, decoded)?;
        Ok(records)
    }

    /// `decoded`, unless the records it went into could not all be held.
    fn finished(&mut self, mut growing: Growing<'_>, decoded: Result<(), DecodeError>) -> Result<(), DecodeError> {
        match (decoded, growing.finish()) {
            (Err(error), _) => Err(error),
            (Ok(()), true) => Ok(()),
            (Ok(()), false) => Err(self.exhausted_at(growing.byte_len())),
        }
    }

    /// The refusal of a read whose output could not grow past `bytes`, this one's and every later one's.
    fn exhausted_at(&mut self, bytes: usize) -> DecodeError {
        let bytes = *self.exhausted.get_or_insert(bytes);
        DecodeError::OutOfMemory { path: self.path.clone(), bytes }
    }

    /// Appends about `max_events` more events to `records`.
    fn decode_into(&mut self, records: &mut impl Records, max_events: usize) -> Result<(), DecodeError> {
        if let Some(bytes) = self.exhausted {
            return Err(self.exhausted_at(bytes));
        }
        let first = records.byte_len();
        let word = self.decoder.word();
        while !self.done {
            if self.end - self.pos < word && !self.eof {
                self.fill()?;
                continue;
            }
            let whole = (self.end - self.pos) / word * word;
            if whole == 0 {
                if self.end > self.pos {
                    return Err(DecodeError::Corrupt {
                        path: self.path.clone(),
                        offset: self.start,
                        message: format!(
                            "file truncated: {} trailing bytes do not make a {word}-byte {} word",
                            self.end - self.pos,
                            self.format.name()
                        ),
                    });
                }
                self.done = true;
                break;
            }
            let wanted = max_events.saturating_sub(records.len_records_from(first));
            let mut sink = Sink {
                records: &mut *records,
                width: self.width,
                height: self.height,
                last_t: self.last_t,
                monotonic: self.options.monotonic,
                t_lo: self.options.t_start.unwrap_or(i64::MIN),
                t_hi: self.options.t_end,
                decoded: self.decoded,
                past_end: false,
                emitted: 0,
                overflow: false,
            };
            let bytes = &self.buffer[self.pos..self.pos + whole];
            let decoded = self.decoder.decode(bytes, self.start, &mut sink, wanted.max(1));
            let (past_end, overflow) = (sink.past_end, sink.overflow);
            (self.last_t, self.decoded) = (sink.last_t, sink.decoded);
            let used =
                decoded.map_err(|(offset, error)| error.into_decode(&self.path, offset, self.width, self.height))?;
            if overflow && records.exhausted() {
                return Err(self.exhausted_at(records.byte_len()));
            }
            if overflow {
                return Err(DecodeError::Corrupt {
                    path: self.path.clone(),
                    offset: self.start,
                    message: "more events than the output was sized for".into(),
                });
            }
            self.pos += used;
            self.start += used as u64;
            if past_end {
                self.done = true;
            }
            if records.len_records_from(first) >= max_events {
                break;
            }
        }
        Ok(())
    }

    /// Every remaining event in one buffer, sized once from the file's length (so a whole
    /// recording costs one allocation, not one per chunk plus a concatenation).
    pub fn read_to_end(&mut self) -> Result<Vec<u8>, DecodeError> {
        let remaining = self.file.metadata().map(|m| m.len().saturating_sub(self.start)).unwrap_or(0) as usize;
        // Events per byte: DAT 1/8, EVT 2.0 at most 1/4, EVT 3.0 typically about 1/2.
        let per_byte = match self.format {
            Format::Dat => 1.0 / 8.0,
            Format::Evt2 => 1.0 / 4.0,
            Format::Evt3 => 0.5,
        };
        let estimate = ((remaining as f64 * per_byte) as usize).min(1 << 28);
        let mut all: Vec<u8> = Vec::new();
        // Only a start: where it cannot be had, the records grow as they come.
        let _ = all.try_reserve_exact(estimate * crate::EVENT_RECORD_SIZE);
        let mut growing = Growing::new(&mut all);
        let decoded = self.decode_all(&mut growing);
        self.finished(growing, decoded)?;
        Ok(all)
    }

    /// Decodes to the end of the file a piece at a time, asking between pieces whether to
    /// stop ([`crate::interrupt`]).
    fn decode_all(&mut self, records: &mut impl Records) -> Result<(), DecodeError> {
        while !self.done {
            if crate::interrupt::requested() {
                return Err(DecodeError::Interrupted { path: self.path.clone() });
            }
            self.decode_into(records, 1 << 20)?;
        }
        Ok(())
    }

    /// Moves the undecoded tail (less than a word) to the front and reads behind it; the
    /// buffer is allocated once.
    fn fill(&mut self) -> Result<(), DecodeError> {
        if self.buffer.is_empty() {
            // No larger than the file needs: a small file does not pay for a 1 MiB buffer.
            let remaining = self.file.metadata().map(|m| m.len().saturating_sub(self.start)).unwrap_or(READ as u64);
            self.buffer = vec![0; (remaining as usize).clamp(16, READ)];
        }
        self.buffer.copy_within(self.pos..self.end, 0);
        self.end -= self.pos;
        self.pos = 0;
        let read = self
            .file
            .read(&mut self.buffer[self.end..])
            .map_err(|source| DecodeError::Io { path: self.path.clone(), source })?;
        self.end += read;
        self.eof = read == 0;
        Ok(())
    }

    /// At most this many events remain: one per DAT record or EVT 2.0 word, twelve per EVT 3.0
    /// word (a full VECT_12). Sizes an output that can never overflow.
    pub fn max_remaining_events(&self) -> u64 {
        let remaining = self.file.metadata().map(|m| m.len()).unwrap_or(0).saturating_sub(self.start);
        match self.format {
            Format::Dat => remaining / RECORD as u64,
            Format::Evt2 => remaining / 4,
            Format::Evt3 => remaining / 2 * 12,
        }
    }

    /// Decodes every remaining event into `out` (sized from [`Reader::max_remaining_events`])
    /// and returns the bytes written.
    pub fn read_into(&mut self, out: &mut [u8]) -> Result<usize, DecodeError> {
        let mut fixed = Fixed { buffer: out, len: 0 };
        self.decode_all(&mut fixed)?;
        Ok(fixed.len)
    }
}

/// A format's decoder, chosen once per file (an enum, so each format's loop is compiled
/// for the output it writes to).
#[derive(Debug)]
enum Decoder {
    Dat(Dat),
    Evt2(Evt2),
    Evt3(Evt3),
}

impl Decoder {
    fn word(&self) -> usize {
        match self {
            Decoder::Dat(d) => d.word(),
            Decoder::Evt2(d) => d.word(),
            Decoder::Evt3(d) => d.word(),
        }
    }

    fn decode<R: Records>(
        &mut self,
        bytes: &[u8],
        offset: u64,
        sink: &mut Sink<'_, R>,
        wanted: usize,
    ) -> Result<usize, (u64, EmitError)> {
        match self {
            Decoder::Dat(d) => d.decode(bytes, offset, sink, wanted),
            Decoder::Evt2(d) => d.decode(bytes, offset, sink, wanted),
            Decoder::Evt3(d) => d.decode(bytes, offset, sink, wanted),
        }
    }
}

/// Where decoded records accumulate: a buffer sized in advance, or a growing vector.
pub(crate) trait Records {
    /// Room for `n` more records (`n` at most 256), to be filled from the front; `None` when a
    /// fixed buffer has no such room.
    fn spare(&mut self, n: usize) -> Option<&mut [u8]>;
    /// Keeps the first `n` records written into the last `spare`.
    fn commit(&mut self, n: usize);
    fn byte_len(&self) -> usize;
    /// Whether a `None` from `spare` means memory ran out (else a fixed buffer is full).
    fn exhausted(&self) -> bool {
        false
    }
    fn len_records_from(&self, first: usize) -> usize {
        (self.byte_len() - first) / crate::EVENT_RECORD_SIZE
    }
}

/// Records written straight into their final place.
struct Fixed<'a> {
    buffer: &'a mut [u8],
    len: usize,
}

impl Records for Fixed<'_> {
    fn spare(&mut self, n: usize) -> Option<&mut [u8]> {
        self.buffer.get_mut(self.len..self.len + n * crate::EVENT_RECORD_SIZE)
    }
    fn commit(&mut self, n: usize) {
        self.len += n * crate::EVENT_RECORD_SIZE;
    }
    fn byte_len(&self) -> usize {
        self.len
    }
}

/// Bytes staged by [`Growing`] before they are appended: one batch of the decoders.
const STAGE: usize = 256 * crate::EVENT_RECORD_SIZE;

/// A vector, appended a batch at a time from a stage that stays in cache, so the vector
/// grows by whole batches (a `Vec`'s spare capacity cannot be written without `unsafe`).
/// Where it cannot grow, it takes no more records (`spare` gives `None`): a refusal to make,
/// where the allocator would abort the process.
pub(crate) struct Growing<'a> {
    vec: &'a mut Vec<u8>,
    stage: [u8; STAGE],
    staged: usize,
    failed: bool,
}

impl<'a> Growing<'a> {
    pub(crate) fn new(vec: &'a mut Vec<u8>) -> Self {
        Growing { vec, stage: [0; STAGE], staged: 0, failed: false }
    }

    /// Appends the staged records; `false` where the vector could not hold every record given.
    pub(crate) fn finish(&mut self) -> bool {
        let staged = std::mem::take(&mut self.staged);
        // Doubling, else exactly what is staged: near the limit the exact growth may still fit.
        let room = self.vec.try_reserve(staged).or_else(|_| self.vec.try_reserve_exact(staged));
        self.failed |= room.is_err();
        if !self.failed {
            self.vec.extend_from_slice(&self.stage[..staged]);
        }
        !self.failed
    }
}

impl Records for Growing<'_> {
    fn spare(&mut self, n: usize) -> Option<&mut [u8]> {
        let bytes = n * crate::EVENT_RECORD_SIZE;
        if self.staged + bytes > STAGE && !self.finish() {
            return None;
        }
        self.stage.get_mut(self.staged..self.staged + bytes)
    }
    fn exhausted(&self) -> bool {
        self.failed
    }
    fn commit(&mut self, n: usize) {
        self.staged += n * crate::EVENT_RECORD_SIZE;
    }
    fn byte_len(&self) -> usize {
        self.vec.len() + self.staged
    }
}

/// Sensor size: from the file when it says so, else from the options, else an error.
fn geometry(path: &str, header: &Header, options: &ReaderOptions) -> Result<(u32, u32), DecodeError> {
    let found = header.width.zip(header.height);
    let hint = header.lines.iter().take(8).cloned().collect::<Vec<_>>().join(" | ");
    geometry_of(path, found, options, &format!(" (the header says: {hint})"))
}

/// Sensor size: `found` in the file, else from the options, else an error naming what to
/// give (`hint`: what the file says instead).
pub(crate) fn geometry_of(
    path: &str,
    found: Option<(u32, u32)>,
    options: &ReaderOptions,
    hint: &str,
) -> Result<(u32, u32), DecodeError> {
    let width = found.map(|(w, _)| w).or(options.width);
    let height = found.map(|(_, h)| h).or(options.height);
    match (width, height) {
        (Some(w), Some(h)) if (1..=65535).contains(&w) && (1..=65535).contains(&h) => Ok((w, h)),
        (Some(w), Some(h)) => Err(DecodeError::Corrupt {
            path: path.to_string(),
            offset: 0,
            message: format!("sensor size {w} x {h} is outside 1..65535"),
        }),
        _ => {
            let missing = match (width, height) {
                (Some(_), None) => "height=",
                (None, Some(_)) => "width=",
                _ => "width= and height=",
            };
            Err(DecodeError::UnknownGeometry { path: path.to_string(), missing: missing.into(), hint: hint.into() })
        }
    }
}

/// Events read before the first one a seek for `t_start` finds (a bisection, a file's own
/// index), so that an event out of order just before it (one the seek stepped over) is still
/// found and reported.
pub const SEEK_MARGIN: u64 = 1 << 16;

/// Stamps of a DAT file read, evenly spaced, to find a wrap of its clock before a seek.
const WRAP_PROBES: u64 = 64;

/// File position from which a DAT file's events at or after `t` are read: [`SEEK_MARGIN`]
/// records before the first record with timestamp >= `t`, found by bisection (records are
/// fixed-size, so it reads O(log n) of them). The bisection compares raw 32-bit stamps, so a
/// `t` past them, or a file whose clock wrapped (a recording over 71 minutes), is read from
/// the start, where the decoder counts the wraps.
fn seek_dat(file: &mut File, data_offset: u64, t: i64) -> std::io::Result<u64> {
    let records = (file.metadata()?.len().saturating_sub(data_offset)) / RECORD as u64;
    let mut stamp_at = |record: u64| -> std::io::Result<i64> {
        let mut stamp = [0u8; 4];
        file.seek(SeekFrom::Start(data_offset + record * RECORD as u64))?;
        file.read_exact(&mut stamp)?;
        Ok(i64::from(u32::from_le_bytes(stamp)))
    };
    if records == 0 || t > i64::from(u32::MAX) {
        return Ok(data_offset);
    }
    // A wrap drops the stamps between two probes unless a whole turn of the clock (71 minutes)
    // lies between them: the first and last stamps alone miss a wrap that ends above the first.
    let mut previous = stamp_at(0)?;
    for probe in 1..=WRAP_PROBES.min(records - 1) {
        let stamp = stamp_at((records - 1) * probe / WRAP_PROBES.min(records - 1))?;
        if stamp < previous {
            return Ok(data_offset);
        }
        previous = stamp;
    }
    let (mut lo, mut hi) = (0u64, records);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if stamp_at(mid)? < t {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    Ok(data_offset + lo.saturating_sub(SEEK_MARGIN) * RECORD as u64)
}
