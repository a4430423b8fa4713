//! The file policy for events that other libraries decode (HDF5 through h5py, AEDAT4, `.npy`):
//! the same sensor, time-order and time-range rules as the Rust decoders, through the same
//! [`Sink`], so every format keeps and refuses the same events with the same messages.

use super::reader::{geometry_of, Growing, Records};
use super::{DecodeError, EmitError, Monotonic, Raw, ReaderOptions, Sink, BATCH};

/// The policy's state across the chunks of one file.
///
/// ```
/// use astw_core::io::{ColumnPolicy, ReaderOptions};
/// let options = ReaderOptions { t_start: Some(20), ..ReaderOptions::default() };
/// let mut policy = ColumnPolicy::new("a.h5", &options, Some((64, 48))).unwrap();
/// let records = policy.apply(&[1, 2, 3], &[0, 0, 0], &[10, 20, 30], &[1, 0, 1]).unwrap();
/// assert_eq!(records.len(), 2 * astw_core::EVENT_RECORD_SIZE);
/// ```
#[derive(Debug)]
pub struct ColumnPolicy {
    path: String,
    width: u32,
    height: u32,
    monotonic: Monotonic,
    t_lo: i64,
    t_hi: Option<i64>,
    last_t: i64,
    decoded: u64,
    past_end: bool,
}

impl ColumnPolicy {
    /// The policy of `options` for the file at `path`, whose sensor size is `found` when the
    /// file gives it (else the options must).
    pub fn new(path: &str, options: &ReaderOptions, found: Option<(u32, u32)>) -> Result<Self, DecodeError> {
        let (width, height) = geometry_of(path, found, options, "")?;
        Ok(ColumnPolicy {
            path: path.to_string(),
            width,
            height,
            monotonic: options.monotonic,
            t_lo: options.t_start.unwrap_or(i64::MIN),
            t_hi: options.t_end,
            last_t: i64::MIN,
            decoded: 0,
            past_end: false,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// True once an event at or past `t_end` was seen: nothing more is wanted.
    pub fn past_end(&self) -> bool {
        self.past_end
    }

    /// Counts `events` skipped by a seek (an index such as DSEC's `ms_to_idx`), so that
    /// messages name positions in the whole file.
    pub fn skip(&mut self, events: u64) {
        self.decoded += events;
    }

    /// One chunk of decoded columns in (any integers: values no sensor has are refused, not
    /// wrapped), the kept events out as packed `EVENT_DTYPE` records.
    pub fn apply(&mut self, x: &[i64], y: &[i64], t: &[i64], p: &[i64]) -> Result<Vec<u8>, DecodeError> {
        let n = t.len();
        if x.len() != n || y.len() != n || p.len() != n {
            return Err(DecodeError::Corrupt {
                path: self.path.clone(),
                offset: 0,
                message: format!(
                    "the event columns differ in length (x {}, y {}, t {}, p {})",
                    x.len(),
                    y.len(),
                    n,
                    p.len()
                ),
            });
        }
        let mut vec = Vec::new();
        let mut records = Growing::new(&mut vec);
        let mut sink = Sink {
            records: &mut records,
            width: self.width,
            height: self.height,
            last_t: self.last_t,
            monotonic: self.monotonic,
            t_lo: self.t_lo,
            t_hi: self.t_hi,
            decoded: self.decoded,
            past_end: self.past_end,
            emitted: 0,
            overflow: false,
        };
        let coordinate = |value: i64| u32::try_from(value).unwrap_or(u32::MAX);
        let mut batch = [Raw::default(); BATCH];
        let mut result = Ok(());
        for start in (0..n).step_by(BATCH) {
            let stop = (start + BATCH).min(n);
            for (i, raw) in (start..stop).zip(batch.iter_mut()) {
                *raw = Raw {
                    t: t[i],
                    x: coordinate(x[i]),
                    y: coordinate(y[i]),
                    at: (i - start) as u32,
                    p: u8::from(p[i] > 0),
                };
            }
            if let Err((at, error)) = sink.take(&batch[..stop - start], start as u64) {
                let index = self.decoded + at;
                result = Err(self.refusal(index, error, x[at as usize], y[at as usize]));
                break;
            }
            if sink.past_end {
                break;
            }
        }
        let (last_t, decoded, past_end, overflow) = (sink.last_t, sink.decoded, sink.past_end, sink.overflow);
        // A chunk whose records could not all be held changes nothing: it can be given again.
        if overflow || !records.finish() {
            return Err(DecodeError::OutOfMemory { path: self.path.clone(), bytes: records.byte_len() });
        }
        (self.last_t, self.decoded, self.past_end) = (last_t, decoded, past_end);
        result?;
        Ok(vec)
    }

    fn refusal(&self, index: u64, error: EmitError, x: i64, y: i64) -> DecodeError {
        match error {
            EmitError::Outside { .. } => DecodeError::OutsideSensor {
                path: self.path.clone(),
                index,
                x,
                y,
                width: self.width,
                height: self.height,
            },
            EmitError::OutOfOrder { index, t, previous } => {
                DecodeError::OutOfOrderEvent { path: self.path.clone(), index, t, previous }
            }
        }
    }
}
