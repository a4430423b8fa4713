//! Event input: borrowed column views and the checks every chunk passes before it is accepted.

use ndarray::ArrayView1;
use thiserror::Error;

/// Timestamps beyond ±2^62 are refused so that tick arithmetic (`T + dt`, `T - t_start`)
/// can never overflow an i64.
pub const TIME_LIMIT: i64 = 1 << 62;

/// Bytes of one event in the `EVENT_DTYPE` layout: x u16, y u16, t i64, p u8, packed, little-endian.
pub const EVENT_RECORD_SIZE: usize = 13;

/// Writes one event into `record` ([`EVENT_RECORD_SIZE`] bytes) in the `EVENT_DTYPE` layout.
#[inline(always)]
pub(crate) fn write_record(record: &mut [u8], x: u16, y: u16, t: i64, p: u8) {
    record[0..2].copy_from_slice(&x.to_le_bytes());
    record[2..4].copy_from_slice(&y.to_le_bytes());
    record[4..12].copy_from_slice(&t.to_le_bytes());
    record[12] = p;
}

/// One chunk of events as four borrowed columns (strided views are fine, e.g. the fields of
/// a structured NumPy array). `p > 0` is ON.
#[derive(Debug, Clone, Copy)]
pub struct EventsView<'a> {
    pub x: ArrayView1<'a, u16>,
    pub y: ArrayView1<'a, u16>,
    pub t: ArrayView1<'a, i64>,
    pub p: ArrayView1<'a, u8>,
}

impl<'a> EventsView<'a> {
    /// Views four slices; handy in Rust code and tests.
    pub fn from_slices(x: &'a [u16], y: &'a [u16], t: &'a [i64], p: &'a [u8]) -> Self {
        EventsView { x: x.into(), y: y.into(), t: t.into(), p: p.into() }
    }
}

/// A chunk of events the engine can read, whatever its memory layout.
pub trait EventSource: Sync {
    fn len(&self) -> usize;
    fn x(&self, index: usize) -> u16;
    fn y(&self, index: usize) -> u16;
    fn t(&self, index: usize) -> i64;
    fn p(&self, index: usize) -> u8;

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Layout errors found before any value is read (e.g. columns of unequal length).
    fn check_layout(&self) -> Result<(), InputError> {
        Ok(())
    }

    /// Calls `visit(x, y, t, p)` for every event, in order.
    fn for_each(&self, mut visit: impl FnMut(u16, u16, i64, u8))
    where
        Self: Sized,
    {
        for i in 0..self.len() {
            visit(self.x(i), self.y(i), self.t(i), self.p(i));
        }
    }

    /// The position of the first event in `start..end` with `t >= limit` (`end` if none), the
    /// events being in time order: a binary search.
    fn lower_bound(&self, start: usize, end: usize, limit: i64) -> usize {
        let (mut low, mut high) = (start, end);
        while low < high {
            let middle = low + (high - low) / 2;
            if self.t(middle) < limit {
                low = middle + 1;
            } else {
                high = middle;
            }
        }
        low
    }

    /// Calls `visit(index, x, y, t)` for every event, in order (a filter's pass).
    fn for_each_indexed(&self, mut visit: impl FnMut(usize, u16, u16, i64))
    where
        Self: Sized,
    {
        for i in 0..self.len() {
            visit(i, self.x(i), self.y(i), self.t(i));
        }
    }

    /// The maxima of x and y, and whether t decreases anywhere: branch-free folds over a
    /// non-empty chunk, all `check_chunk` needs to pass a valid one.
    fn folds(&self) -> Folds {
        self.folds_in(0, self.len())
    }

    /// [`EventSource::folds`] of the events `start..stop` (at least one).
    fn folds_in(&self, start: usize, stop: usize) -> Folds {
        let (mut max_x, mut max_y) = (0u16, 0u16);
        for i in start..stop {
            max_x = max_x.max(self.x(i));
            max_y = max_y.max(self.y(i));
        }
        let mut decreasing = false;
        let mut previous = self.t(start);
        for i in start + 1..stop {
            let t = self.t(i);
            decreasing |= t < previous;
            previous = t;
        }
        Folds { max_x, max_y, decreasing }
    }
}

/// See [`EventSource::folds`].
pub struct Folds {
    pub max_x: u16,
    pub max_y: u16,
    pub decreasing: bool,
}

impl EventSource for EventsView<'_> {
    fn len(&self) -> usize {
        self.t.len()
    }
    #[inline]
    fn x(&self, index: usize) -> u16 {
        self.x[index]
    }
    #[inline]
    fn y(&self, index: usize) -> u16 {
        self.y[index]
    }
    #[inline]
    fn t(&self, index: usize) -> i64 {
        self.t[index]
    }
    #[inline]
    fn p(&self, index: usize) -> u8 {
        self.p[index]
    }
    fn check_layout(&self) -> Result<(), InputError> {
        let (x, y, t, p) = (self.x.len(), self.y.len(), self.t.len(), self.p.len());
        if x != t || y != t || p != t {
            return Err(InputError::LengthMismatch { x, y, t, p });
        }
        Ok(())
    }
}

/// Events as packed `EVENT_DTYPE` records (x u16, y u16, t i64, p u8, little-endian, 13 bytes
/// each): read in place from a structured array, whose fields NumPy cannot hand over as
/// aligned views.
#[derive(Debug, Clone, Copy)]
pub struct RecordsView<'a> {
    bytes: &'a [u8],
}

impl<'a> RecordsView<'a> {
    /// `bytes` must hold whole records.
    pub fn new(bytes: &'a [u8]) -> Result<Self, InputError> {
        if !bytes.len().is_multiple_of(EVENT_RECORD_SIZE) {
            return Err(InputError::PartialRecord { bytes: bytes.len() });
        }
        Ok(RecordsView { bytes })
    }

    #[inline]
    fn field<const N: usize>(&self, index: usize, offset: usize) -> [u8; N] {
        let start = index * EVENT_RECORD_SIZE + offset;
        self.bytes[start..start + N].try_into().expect("field width")
    }
}

/// The fields of one `EVENT_DTYPE` record.
#[inline(always)]
fn unpack(record: &[u8; EVENT_RECORD_SIZE]) -> (u16, u16, i64, u8) {
    let t: [u8; 8] = record[4..12].try_into().expect("t width");
    (
        u16::from_le_bytes([record[0], record[1]]),
        u16::from_le_bytes([record[2], record[3]]),
        i64::from_le_bytes(t),
        record[12],
    )
}

impl EventSource for RecordsView<'_> {
    fn len(&self) -> usize {
        self.bytes.len() / EVENT_RECORD_SIZE
    }
    #[inline]
    fn x(&self, index: usize) -> u16 {
        u16::from_le_bytes(self.field(index, 0))
    }
    #[inline]
    fn y(&self, index: usize) -> u16 {
        u16::from_le_bytes(self.field(index, 2))
    }
    #[inline]
    fn t(&self, index: usize) -> i64 {
        i64::from_le_bytes(self.field(index, 4))
    }
    #[inline]
    fn p(&self, index: usize) -> u8 {
        self.bytes[index * EVENT_RECORD_SIZE + 12]
    }

    // The record-wise passes below read each record as one fixed-size slice, with no bounds
    // check per field, where reading it field by field would check each.
    fn for_each(&self, mut visit: impl FnMut(u16, u16, i64, u8)) {
        for record in self.bytes.chunks_exact(EVENT_RECORD_SIZE) {
            let (x, y, t, p) = unpack(record.try_into().expect("record width"));
            visit(x, y, t, p);
        }
    }

    fn folds_in(&self, start: usize, stop: usize) -> Folds {
        let records = RecordsView { bytes: &self.bytes[start * EVENT_RECORD_SIZE..stop * EVENT_RECORD_SIZE] };
        let (mut max_x, mut max_y, mut decreasing, mut previous) = (0u16, 0u16, false, i64::MIN);
        records.for_each(|x, y, t, _| {
            max_x = max_x.max(x);
            max_y = max_y.max(y);
            decreasing |= t < previous;
            previous = t;
        });
        Folds { max_x, max_y, decreasing }
    }
}

/// Events `start..stop` of another source.
pub struct EventRange<'a, S> {
    events: &'a S,
    start: usize,
    stop: usize,
}

impl<'a, S> EventRange<'a, S> {
    pub fn new(events: &'a S, start: usize, stop: usize) -> Self {
        EventRange { events, start, stop }
    }
}

impl<S: EventSource> EventSource for EventRange<'_, S> {
    fn len(&self) -> usize {
        self.stop - self.start
    }
    fn x(&self, index: usize) -> u16 {
        self.events.x(self.start + index)
    }
    fn y(&self, index: usize) -> u16 {
        self.events.y(self.start + index)
    }
    fn t(&self, index: usize) -> i64 {
        self.events.t(self.start + index)
    }
    fn p(&self, index: usize) -> u8 {
        self.events.p(self.start + index)
    }
    fn folds_in(&self, start: usize, stop: usize) -> Folds {
        self.events.folds_in(self.start + start, self.start + stop)
    }
}

/// Why a chunk was refused. Indices are positions inside the refused chunk; nothing of the
/// chunk was accepted, so it can be fixed and pushed again.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum InputError {
    #[error("x, y, t and p must have the same length, got {x}, {y}, {t} and {p} events")]
    LengthMismatch { x: usize, y: usize, t: usize, p: usize },
    #[error(
        "{field}[{index}] = {value} is outside the sensor: {field} must satisfy \
         0 <= {field} < {limit} (the Config's {dimension}); fix the Config or drop such events"
    )]
    OutOfSensor { field: &'static str, index: usize, value: i64, limit: u32, dimension: &'static str },
    #[error(
        "t[{index}] = {t} is below t[{previous_index}] = {previous}: timestamps must be \
         non-decreasing; sort the chunk by t (np.argsort(t, kind='stable'))"
    )]
    Decreasing { index: usize, t: i64, previous_index: usize, previous: i64 },
    #[error(
        "t[{index}] = {t} is below the last accepted timestamp {last}: each chunk must \
         continue the stream in time order"
    )]
    BeforeLast { index: usize, t: i64, last: i64 },
    #[error(
        "t[{index}] = {t} is below the watermark {watermark} given to advance(): no event \
         earlier than a watermark can be placed any more"
    )]
    BeforeWatermark { index: usize, t: i64, watermark: i64 },
    #[error("t[{index}] = {t} is below t0 = {t0}: t0 must be <= the first event's timestamp")]
    BeforeStart { index: usize, t: i64, t0: i64 },
    #[error(
        "t[{index}] = {t} is below {last}, the last timestamp this filter took: a filter keeps one \
         stream's per-pixel state, so each chunk must continue its stream in time order; make a new \
         filter for each stream"
    )]
    BeforeFilterLast { index: usize, t: i64, last: i64 },
    #[error("{bytes} bytes are not a whole number of {EVENT_RECORD_SIZE}-byte EVENT_DTYPE records")]
    PartialRecord { bytes: usize },
    #[error("t[{index}] = {t} is outside the supported range -2^62 <= t <= 2^62")]
    TimeRange { index: usize, t: i64 },
    #[error(
        "this stream is finished (flush() was called on it); start another stream with a new \
         Partitioner or FrameStream"
    )]
    Finished,
    #[error(
        "the recording changed after it was checked ({reason}); keep its arrays unchanged until the \
         iteration is done, or pass a copy"
    )]
    Changed { reason: Box<InputError> },
    /// The call stopped part-way because its caller asked ([`crate::interrupt`]).
    #[error("the call was interrupted: its caller asked it to stop")]
    Interrupted,
    #[error(
        "this stream was interrupted part-way through a call (Ctrl-C), so windows that call had \
         completed were never returned; start another stream with a new Partitioner or \
         FrameStream"
    )]
    WasInterrupted,
    #[error(
        "this call would complete at least {windows} windows of {window_bytes} bytes each (their \
         grids), more than this machine can allocate: advance() through the pause in steps \
         first, or use astw.partition, which does"
    )]
    TooManyWindows { windows: usize, window_bytes: usize },
    #[error(
        "this call could complete up to {windows} windows of {window_bytes} bytes each (a patch \
         at dt_min all along), more than this machine can allocate: push smaller chunks, or use \
         astw.partition, which takes a recording a few windows at a time"
    )]
    MaybeTooManyWindows { windows: usize, window_bytes: usize },
    #[error(
        "the event buffer cannot grow by this chunk's {events} events: this process has no \
         room left for {bytes} more bytes (a memory or address-space limit). The buffer holds \
         about max(t_ref, dt_max) of the stream, so raise the limit, push less at once, or use \
         a shorter t_ref and dt_max"
    )]
    BufferGrowth { events: usize, bytes: usize },
}

impl InputError {
    /// The same refusal of a chunk that starts `by` events later in a recording: its
    /// positions counted from the recording's start.
    pub(crate) fn shifted(mut self, by: usize) -> Self {
        match &mut self {
            InputError::OutOfSensor { index, .. }
            | InputError::BeforeLast { index, .. }
            | InputError::BeforeWatermark { index, .. }
            | InputError::BeforeStart { index, .. }
            | InputError::BeforeFilterLast { index, .. }
            | InputError::TimeRange { index, .. } => *index += by,
            InputError::Decreasing { index, previous_index, .. } => {
                (*index, *previous_index) = (*index + by, *previous_index + by)
            }
            _ => {}
        }
        self
    }
}

/// Checks a chunk against the sensor and against what the stream already holds: the
/// previous timestamp `floor` (with the reason it is a floor). Pure: changes nothing.
pub(crate) fn check_chunk(
    events: &impl EventSource,
    width: u32,
    height: u32,
    floor: Option<Floor>,
) -> Result<(), InputError> {
    events.check_layout()?;
    let n = events.len();
    if n == 0 || is_valid(events, width, height, floor) {
        return Ok(());
    }
    // Something is wrong: find the first offence, field by field, for the message.
    let outside = |field: &'static str, limit: u32, dimension: &'static str, read: &dyn Fn(usize) -> u16| {
        (0..n).find(|&i| u32::from(read(i)) >= limit).map(|index| InputError::OutOfSensor {
            field,
            index,
            value: i64::from(read(index)),
            limit,
            dimension,
        })
    };
    if let Some(error) = outside("x", width, "width", &|i| events.x(i)) {
        return Err(error);
    }
    if let Some(error) = outside("y", height, "height", &|i| events.y(i)) {
        return Err(error);
    }
    let mut previous: Option<i64> = None;
    for index in 0..n {
        let t = events.t(index);
        if !(-TIME_LIMIT..=TIME_LIMIT).contains(&t) {
            return Err(InputError::TimeRange { index, t });
        }
        match previous {
            Some(prev) if t < prev => {
                return Err(InputError::Decreasing { index, t, previous_index: index - 1, previous: prev })
            }
            None => {
                if let Some(floor) = floor {
                    floor.check(index, t)?;
                }
            }
            _ => {}
        }
        previous = Some(t);
    }
    Ok(())
}

/// Whether a non-empty chunk passes every check of [`check_chunk`]: the folds over the
/// events, then the range and the floor of the first and last timestamps, which bound all
/// the others once t does not decrease.
fn is_valid(events: &impl EventSource, width: u32, height: u32, floor: Option<Floor>) -> bool {
    let Folds { max_x, max_y, decreasing } = events.folds();
    let (first, last) = (events.t(0), events.t(events.len() - 1));
    u32::from(max_x) < width
        && u32::from(max_y) < height
        && !decreasing
        && first >= -TIME_LIMIT
        && last <= TIME_LIMIT
        && floor.is_none_or(|floor| floor.check(0, first).is_ok())
}

/// The lowest timestamp the next event may carry, and why.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Floor {
    LastEvent(i64),
    Watermark(i64),
    Start(i64),
    /// The last event a filter took (a filter is a stream of its own).
    FilterLast(i64),
}

impl Floor {
    fn check(self, index: usize, t: i64) -> Result<(), InputError> {
        match self {
            Floor::LastEvent(last) if t < last => Err(InputError::BeforeLast { index, t, last }),
            Floor::Watermark(watermark) if t < watermark => Err(InputError::BeforeWatermark { index, t, watermark }),
            Floor::Start(t0) if t < t0 => Err(InputError::BeforeStart { index, t, t0 }),
            Floor::FilterLast(last) if t < last => Err(InputError::BeforeFilterLast { index, t, last }),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_name_field_and_index() {
        let (x, y, t, p) = ([1u16, 9], [0u16, 0], [5i64, 6], [1u8, 0]);
        let view = EventsView::from_slices(&x, &y, &t, &p);
        let err = check_chunk(&view, 8, 8, None).unwrap_err();
        assert_eq!(err, InputError::OutOfSensor { field: "x", index: 1, value: 9, limit: 8, dimension: "width" });
        assert!(err.to_string().starts_with("x[1] = 9 is outside the sensor"));

        let t = [5i64, 4];
        let view = EventsView::from_slices(&x, &y, &t, &p);
        assert!(matches!(
            check_chunk(&view, 16, 8, None),
            Err(InputError::Decreasing { index: 1, t: 4, previous_index: 0, previous: 5 })
        ));
        let t = [5i64, 6];
        let view = EventsView::from_slices(&x, &y, &t, &p);
        assert!(matches!(
            check_chunk(&view, 16, 8, Some(Floor::Watermark(6))),
            Err(InputError::BeforeWatermark { index: 0, t: 5, watermark: 6 })
        ));
        assert!(check_chunk(&view, 16, 8, Some(Floor::LastEvent(5))).is_ok());

        let mut record = vec![0u8; EVENT_RECORD_SIZE];
        record[0..2].copy_from_slice(&3u16.to_le_bytes());
        record[4..12].copy_from_slice(&(-7i64).to_le_bytes());
        record[12] = 1;
        let records = RecordsView::new(&record).unwrap();
        assert_eq!((records.x(0), records.y(0), records.t(0), records.p(0)), (3, 0, -7, 1));
        assert!(RecordsView::new(&record[..5]).is_err());
    }
}
