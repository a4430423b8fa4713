//! A file read in bounded chunks: header, format, geometry, then events chunk by chunk with
//! flat memory whatever the file's size.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

use super::dat::{Dat, RECORD};
use super::evt2::Evt2;
use super::evt3::Evt3;
use super::{parse_header, Decode, DecodeError, Format, Header, Sink};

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
    decoder: Box<dyn Decode + Send + Sync>,
    buffer: Vec<u8>,
    /// File position of `buffer[0]`.
    start: u64,
    eof: bool,
    last_t: Option<i64>,
    decoded: u64,
    done: bool,
}

impl std::fmt::Debug for Reader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reader").field("path", &self.path).field("format", &self.format).finish()
    }
}

impl Reader {
    /// Opens `path`, reads its header and positions at the first wanted event.
    pub fn open(path: &str, options: ReaderOptions) -> Result<Self, DecodeError> {
        let io = |source| DecodeError::Io { path: path.to_string(), source };
        let corrupt = |offset: u64, message: String| DecodeError::Corrupt { path: path.to_string(), offset, message };
        let mut file = File::open(path).map_err(io)?;
        let mut head = Vec::new();
        (&mut file).take(MAX_HEADER as u64).read_to_end(&mut head).map_err(io)?;
        let mut header = parse_header(&head, path)?;
        let extension =
            std::path::Path::new(path).extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let format = match (options.format, header.format) {
            (Some(format), _) | (None, Some(format)) => format,
            (None, None) if extension == "dat" => Format::Dat,
            (None, None) => {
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
        let decoder: Box<dyn Decode + Send + Sync> = match format {
            Format::Dat => Box::<Dat>::default(),
            Format::Evt2 => Box::<Evt2>::default(),
            Format::Evt3 => Box::<Evt3>::default(),
        };
        let mut start = header.data_offset;
        if format == Format::Dat {
            if let Some(t_start) = options.t_start {
                start = seek_dat(&mut file, header.data_offset, t_start).map_err(io)?;
            }
        }
        file.seek(SeekFrom::Start(start)).map_err(io)?;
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
            start,
            eof: false,
            last_t: None,
            decoded: 0,
            done: false,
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
        let mut records = Vec::with_capacity(max_events.min(1 << 22) * crate::EVENT_RECORD_SIZE);
        let word = self.decoder.word();
        while !self.done {
            if self.buffer.len() < word && !self.eof {
                self.fill()?;
                continue;
            }
            let whole = self.buffer.len() / word * word;
            if whole == 0 {
                if !self.buffer.is_empty() {
                    return Err(DecodeError::Corrupt {
                        path: self.path.clone(),
                        offset: self.start,
                        message: format!(
                            "file truncated: {} trailing bytes do not make a {word}-byte {} word",
                            self.buffer.len(),
                            self.format.name()
                        ),
                    });
                }
                self.done = true;
                break;
            }
            let mut sink = Sink {
                records: &mut records,
                width: self.width,
                height: self.height,
                last_t: &mut self.last_t,
                monotonic: self.options.monotonic,
                t_start: self.options.t_start,
                t_end: self.options.t_end,
                decoded: &mut self.decoded,
                past_end: false,
                emitted: 0,
            };
            let wanted = max_events.saturating_sub(records_len(sink.records));
            let used = self
                .decoder
                .decode(&self.buffer[..whole], self.start, &mut sink, wanted.max(1))
                .map_err(|(offset, error)| error.into_decode(&self.path, offset, self.width, self.height))?;
            let past_end = sink.past_end;
            self.buffer.drain(..used);
            self.start += used as u64;
            if past_end {
                self.done = true;
            }
            if records.len() / crate::EVENT_RECORD_SIZE >= max_events {
                break;
            }
        }
        Ok(records)
    }

    /// Reads the next piece of the file behind what is buffered.
    fn fill(&mut self) -> Result<(), DecodeError> {
        let old = self.buffer.len();
        self.buffer.resize(old + READ, 0);
        let read = self
            .file
            .read(&mut self.buffer[old..])
            .map_err(|source| DecodeError::Io { path: self.path.clone(), source })?;
        self.buffer.truncate(old + read);
        self.eof = read == 0;
        Ok(())
    }
}

fn records_len(records: &[u8]) -> usize {
    records.len() / crate::EVENT_RECORD_SIZE
}

/// Sensor size: from the file when it says so, else from the options, else an error.
fn geometry(path: &str, header: &Header, options: &ReaderOptions) -> Result<(u32, u32), DecodeError> {
    let width = header.width.or(options.width);
    let height = header.height.or(options.height);
    match (width, height) {
        (Some(w), Some(h)) if (1..=65535).contains(&w) && (1..=65535).contains(&h) => Ok((w, h)),
        (Some(w), Some(h)) => Err(DecodeError::Corrupt {
            path: path.to_string(),
            offset: 0,
            message: format!("sensor size {w} x {h} is outside 1..65535"),
        }),
        _ => {
            let hint = header.lines.iter().take(8).cloned().collect::<Vec<_>>().join(" | ");
            Err(DecodeError::UnknownGeometry { path: path.to_string(), hint })
        }
    }
}

/// File position of the first DAT record with timestamp >= `t`: records are fixed-size, so
/// a binary search reads O(log n) of them (timestamps assumed not to wrap before `t`).
fn seek_dat(file: &mut File, data_offset: u64, t: i64) -> std::io::Result<u64> {
    let records = (file.metadata()?.len().saturating_sub(data_offset)) / RECORD as u64;
    let (mut lo, mut hi) = (0u64, records);
    let mut stamp = [0u8; 4];
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        file.seek(SeekFrom::Start(data_offset + mid * RECORD as u64))?;
        file.read_exact(&mut stamp)?;
        if i64::from(u32::from_le_bytes(stamp)) < t {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    Ok(data_offset + lo * RECORD as u64)
}
