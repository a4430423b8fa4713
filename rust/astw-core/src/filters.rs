//! Event filters, applied before the clock: each keeps or drops an event from what came before
//! it in the stream alone, so the events kept are the same however the stream is split.
//!
//! - [`Refractory`]: an event is dropped when its pixel had an event (kept or not) less than
//!   `period` before it (`t - t_previous <= period`); a pixel's first event is kept.
//! - [`BackgroundActivity`]: an event is kept when one of its four neighbouring pixels had an
//!   event (kept or not) less than `window` before it (`t - t_neighbour < window`); isolated
//!   events, sensor noise, are dropped.
//! - [`HotPixels`]: time is cut into bins `[k * period, (k + 1) * period)`; at the end of a bin
//!   a pixel with at least `min_events` events there and at least `factor` times the mean count
//!   of its (up to eight) neighbours, or 1 if more, is hot for the next bin, whose events of it
//!   are dropped. The pixels ever dropped are listed.

use thiserror::Error;

use crate::config::{sensor_side, SENSOR_SIDE};
use crate::recycle::zeroed;
use crate::EventSource;

/// Why a filter cannot be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FilterError {
    /// A parameter that breaks its rule.
    #[error("{name} {rule}, got {value}")]
    Parameter { name: &'static str, rule: &'static str, value: String },
    /// The per-pixel state does not fit the memory this process can allocate now.
    #[error(
        "a filter of a {width} x {height} sensor keeps {bytes} bytes of per-pixel state, more than this process \
         can allocate now: crop the events to a smaller sensor"
    )]
    TooLarge { width: u32, height: u32, bytes: u128 },
}

fn parameter(name: &'static str, rule: &'static str, value: impl ToString) -> FilterError {
    FilterError::Parameter { name, rule, value: value.to_string() }
}

fn check_sensor(width: u32, height: u32) -> Result<usize, FilterError> {
    for (name, value) in [("width", width), ("height", height)] {
        if sensor_side(i64::from(value)).is_none() {
            return Err(parameter(name, SENSOR_SIDE, value));
        }
    }
    Ok(width as usize * height as usize)
}

/// A filter's per-pixel state, all zeros, refused (not aborted) where the process cannot
/// allocate it. Its pages are paid for as the stream first touches them, so a sensor larger
/// than the events' part of it costs what those events touch.
fn per_pixel<T: Clone + Default>(pixels: usize, (width, height): (u32, u32)) -> Result<Vec<T>, FilterError> {
    zeroed(pixels).ok_or(FilterError::TooLarge { width, height, bytes: (pixels * std::mem::size_of::<T>()) as u128 })
}

fn positive(name: &'static str, value: i64) -> Result<i64, FilterError> {
    if value >= 1 {
        Ok(value)
    } else {
        Err(parameter(name, "must be >= 1 (time units)", value))
    }
}

/// A pixel's latest time, as kept in zeroed memory: 0 is "no event yet" (`i64::MIN`, which
/// no checked stream holds), and every other time maps to itself one to one.
#[inline]
fn stamp(t: i64) -> u64 {
    (t as u64) ^ (1 << 63)
}

#[inline]
fn time_of(stamp: u64) -> Option<i64> {
    (stamp != 0).then_some((stamp ^ (1 << 63)) as i64)
}

/// What every filter does: decide, event by event in stream order, whether to keep it.
pub trait Filter {
    /// Whether to keep the event; updates the filter's state with it either way.
    fn keep(&mut self, x: u16, y: u16, t: i64) -> bool;

    /// The kept events' positions in `events` (which the caller checked for the sensor and
    /// time order).
    fn kept(&mut self, events: &impl EventSource) -> Vec<u32>
    where
        Self: Sized,
    {
        let mut kept = Vec::with_capacity(events.len());
        events.for_each_indexed(|i, x, y, t| {
            if self.keep(x, y, t) {
                kept.push(i as u32);
            }
        });
        kept
    }
}

/// Drops events within `period` of their pixel's previous event.
///
/// ```
/// use astw_core::{Filter, Refractory};
/// let mut filter = Refractory::new(4, 4, 100).unwrap();
/// // Each event restarts the period, kept or not (as Tonic's RefractoryPeriod does).
/// assert_eq!([0, 50, 100, 101, 250].map(|t| filter.keep(1, 1, t)), [true, false, false, false, true]);
/// ```
#[derive(Debug, Clone)]
pub struct Refractory {
    width: usize,
    period: i64,
    last: Vec<u64>,
}

impl Refractory {
    pub fn new(width: u32, height: u32, period: i64) -> Result<Self, FilterError> {
        let pixels = check_sensor(width, height)?;
        let period = positive("period", period)?;
        Ok(Refractory { width: width as usize, period, last: per_pixel(pixels, (width, height))? })
    }
}

impl Filter for Refractory {
    #[inline]
    fn keep(&mut self, x: u16, y: u16, t: i64) -> bool {
        let previous = std::mem::replace(&mut self.last[usize::from(y) * self.width + usize::from(x)], stamp(t));
        time_of(previous).is_none_or(|previous| t.saturating_sub(previous) > self.period)
    }
}

/// Keeps events with a neighbour's event less than `window` before them.
///
/// ```
/// use astw_core::{BackgroundActivity, Filter};
/// let mut filter = BackgroundActivity::new(4, 4, 1_000).unwrap();
/// assert!(!filter.keep(1, 1, 0)); // alone
/// assert!(filter.keep(2, 1, 500)); // its left neighbour fired 500 before
/// assert!(!filter.keep(3, 3, 600)); // (2, 3) and (3, 2) never fired
/// ```
#[derive(Debug, Clone)]
pub struct BackgroundActivity {
    width: usize,
    height: usize,
    window: i64,
    last: Vec<u64>,
}

impl BackgroundActivity {
    pub fn new(width: u32, height: u32, window: i64) -> Result<Self, FilterError> {
        let pixels = check_sensor(width, height)?;
        Ok(BackgroundActivity {
            width: width as usize,
            height: height as usize,
            window: positive("window", window)?,
            last: per_pixel(pixels, (width, height))?,
        })
    }
}

impl Filter for BackgroundActivity {
    #[inline]
    fn keep(&mut self, x: u16, y: u16, t: i64) -> bool {
        let (x, y) = (usize::from(x), usize::from(y));
        let at = y * self.width + x;
        let recent = |neighbour: usize| {
            time_of(self.last[neighbour]).is_some_and(|previous| t.saturating_sub(previous) < self.window)
        };
        let keep = (x > 0 && recent(at - 1))
            || (x + 1 < self.width && recent(at + 1))
            || (y > 0 && recent(at - self.width))
            || (y + 1 < self.height && recent(at + self.width));
        self.last[at] = stamp(t);
        keep
    }
}

/// Drops the events of pixels far more active than their neighbours, judged bin by bin.
///
/// ```
/// use astw_core::{Filter, HotPixels};
/// let mut filter = HotPixels::new(8, 8, 1_000, 10.0, 20).unwrap();
/// let first: Vec<bool> = (0..50).map(|i| filter.keep(3, 3, i)).collect(); // bin 0: judged after it
/// assert!(first.iter().all(|&kept| kept));
/// assert!(!filter.keep(3, 3, 1_000)); // bin 1: (3, 3) was hot in bin 0
/// assert!(filter.keep(4, 3, 1_001));
/// assert_eq!(filter.dropped_pixels(), vec![(3, 3)]);
/// ```
#[derive(Debug, Clone)]
pub struct HotPixels {
    width: usize,
    height: usize,
    period: i64,
    factor: f64,
    min_events: u32,
    /// The bin being counted (`None` before the first event).
    bin: Option<i64>,
    counts: Vec<u32>,
    /// Pixels with a count in the current bin, and those that reached `min_events`.
    touched: Vec<u32>,
    candidates: Vec<u32>,
    /// Per pixel, [`HOT`] in the current bin and [`DROPPED`] ever; the pixels of each, listed.
    flags: Vec<u8>,
    hot_list: Vec<u32>,
    dropped_list: Vec<u32>,
}

/// A pixel hot in the bin being counted.
const HOT: u8 = 1;
/// A pixel whose events were dropped.
const DROPPED: u8 = 2;

impl HotPixels {
    pub fn new(width: u32, height: u32, period: i64, factor: f64, min_events: u32) -> Result<Self, FilterError> {
        let pixels = check_sensor(width, height)?;
        if !(factor.is_finite() && factor >= 1.0) {
            return Err(parameter("factor", "must be finite and >= 1", factor));
        }
        if min_events < 1 {
            return Err(parameter("min_events", "must be >= 1", min_events));
        }
        Ok(HotPixels {
            width: width as usize,
            height: height as usize,
            period: positive("period", period)?,
            factor,
            min_events,
            bin: None,
            counts: per_pixel(pixels, (width, height))?,
            touched: Vec::new(),
            candidates: Vec::new(),
            flags: per_pixel(pixels, (width, height))?,
            hot_list: Vec::new(),
            dropped_list: Vec::new(),
        })
    }

    /// `(x, y)` of every pixel whose events were dropped, in row-major order.
    pub fn dropped_pixels(&self) -> Vec<(u16, u16)> {
        self.row_major(&self.dropped_list)
    }

    /// Pixels hot in the bin being counted, row-major.
    pub fn hot_pixels(&self) -> Vec<(u16, u16)> {
        self.row_major(&self.hot_list)
    }

    fn row_major(&self, pixels: &[u32]) -> Vec<(u16, u16)> {
        let mut pixels = pixels.to_vec();
        pixels.sort_unstable();
        pixels.into_iter().map(|i| ((i as usize % self.width) as u16, (i as usize / self.width) as u16)).collect()
    }

    /// Ends the bin being counted and starts `bin`: the hot pixels of the ended one are hot in
    /// `bin` if it directly follows, else none is.
    fn start_bin(&mut self, bin: i64) {
        for &pixel in &self.hot_list {
            self.flags[pixel as usize] &= !HOT;
        }
        self.hot_list.clear();
        if self.bin == Some(bin - 1) {
            for &pixel in &self.candidates {
                if self.is_hot(pixel as usize) {
                    self.hot_list.push(pixel);
                }
            }
            for &pixel in &self.hot_list {
                self.flags[pixel as usize] |= HOT;
            }
        }
        for &pixel in &self.touched {
            self.counts[pixel as usize] = 0;
        }
        self.touched.clear();
        self.candidates.clear();
        self.bin = Some(bin);
    }

    fn is_hot(&self, pixel: usize) -> bool {
        let (x, y) = (pixel % self.width, pixel / self.width);
        let (mut sum, mut neighbours) = (0u64, 0u32);
        for ny in y.saturating_sub(1)..=(y + 1).min(self.height - 1) {
            for nx in x.saturating_sub(1)..=(x + 1).min(self.width - 1) {
                if (nx, ny) != (x, y) {
                    sum += u64::from(self.counts[ny * self.width + nx]);
                    neighbours += 1;
                }
            }
        }
        let mean = if neighbours == 0 { 0.0 } else { sum as f64 / f64::from(neighbours) };
        f64::from(self.counts[pixel]) >= self.factor * mean.max(1.0)
    }
}

impl Filter for HotPixels {
    #[inline]
    fn keep(&mut self, x: u16, y: u16, t: i64) -> bool {
        let bin = t.div_euclid(self.period);
        if self.bin != Some(bin) {
            self.start_bin(bin);
        }
        let pixel = usize::from(y) * self.width + usize::from(x);
        let count = &mut self.counts[pixel];
        if *count == 0 {
            self.touched.push(pixel as u32);
        }
        *count += 1;
        if *count == self.min_events {
            self.candidates.push(pixel as u32);
        }
        let flags = &mut self.flags[pixel];
        if *flags & HOT == 0 {
            return true;
        }
        if *flags & DROPPED == 0 {
            *flags |= DROPPED;
            self.dropped_list.push(pixel as u32);
        }
        false
    }
}

/// A filter over a stream pushed in chunks: each chunk is checked as a partitioner checks it
/// (inside the sensor, in time order, not before the previous chunk), and a refused chunk
/// changes nothing.
#[derive(Debug, Clone)]
pub struct Filtered<F> {
    pub filter: F,
    width: u32,
    height: u32,
    last: Option<i64>,
}

impl<F: Filter> Filtered<F> {
    pub fn new(filter: F, width: u32, height: u32) -> Self {
        Filtered { filter, width, height, last: None }
    }

    /// The positions in `events` of the events kept.
    ///
    /// ```
    /// use astw_core::{EventsView, Filtered, Refractory};
    /// let mut filtered = Filtered::new(Refractory::new(4, 4, 10).unwrap(), 4, 4);
    /// let (x, y, t, p) = ([1u16, 1, 2], [0u16, 0, 0], [0i64, 5, 6], [1u8, 1, 0]);
    /// assert_eq!(filtered.apply(&EventsView::from_slices(&x, &y, &t, &p)).unwrap(), vec![0, 2]);
    /// ```
    pub fn apply(&mut self, events: &impl EventSource) -> Result<Vec<u32>, crate::InputError> {
        crate::events::check_chunk(events, self.width, self.height, self.last.map(crate::events::Floor::FilterLast))?;
        if !events.is_empty() {
            self.last = Some(events.t(events.len() - 1));
        }
        Ok(self.filter.kept(events))
    }
}
