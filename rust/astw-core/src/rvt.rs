//! RVT's stacked histogram (its `StackedHistogram` in fast mode), to the bit: the baseline a
//! user checks a pipeline against before comparing ASTW with it.
//!
//! Events are binned by `floor(float32(t - t_first) / float32(max(t_last - t_first, 1)) *
//! float32(bins))`, clamped to `bins - 1`, all in float32 as PyTorch computes it; polarities
//! below 0 count as 0. Counts accumulate in uint8 and wrap past 255 (RVT's overflow, which only
//! hot pixels reach), then are clipped at `cutoff` (at most 255). Channel `p * bins + b`.

use crate::events::InputError;
use crate::recycle::has_room;
use crate::EventSource;
use thiserror::Error;

/// What [`rvt_histogram`] refuses, each with what to change.
#[derive(Debug, Error)]
pub enum HistogramError {
    #[error(
        "bins must be 1..=1024, cutoff 1..=255 and the sensor 1..=65535 pixels each way, got bins={bins}, \
         cutoff={cutoff}, {width} x {height}"
    )]
    Parameters { bins: i64, cutoff: i64, height: i64, width: i64 },
    #[error("event {index} at x={x}, y={y} lies outside the {width} x {height} sensor (width x height)")]
    OutsideSensor { index: usize, x: u16, y: u16, width: usize, height: usize },
    #[error("t[{index}] is below t[{previous}]: RVT's histogram needs events in time order")]
    Unsorted { index: usize, previous: usize },
    #[error(
        "RVT's histogram of {bins} bins per polarity on a {width} x {height} sensor takes {bytes} bytes, more \
         than this process can allocate: use fewer bins or crop the events to a smaller sensor"
    )]
    TooLarge { bins: usize, width: usize, height: usize, bytes: usize },
    #[error(transparent)]
    Input(#[from] InputError),
}

/// RVT's stacked histogram of `events`, `(2 * bins, height, width)` row-major, with the
/// arguments as a caller gave them checked first: the ranges, the events inside the sensor and
/// in time order, and room for the output (refused, where allocating it would abort).
///
/// ```
/// use astw_core::{rvt_histogram, EventsView, HistogramError};
/// let (x, y, t, p) = ([0u16, 1, 1], [0u16, 0, 0], [0i64, 5, 10], [1u8, 0, 1]);
/// let events = EventsView::from_slices(&x, &y, &t, &p);
/// assert_eq!(rvt_histogram(&events, 2, 10, 1, 2).unwrap(), vec![0, 0, 0, 1, 1, 0, 0, 1]);
/// assert!(matches!(rvt_histogram(&events, 2, 10, 1, 1), Err(HistogramError::OutsideSensor { index: 1, .. })));
/// ```
pub fn rvt_histogram(
    events: &impl EventSource,
    bins: i64,
    cutoff: i64,
    height: i64,
    width: i64,
) -> Result<Vec<u8>, HistogramError> {
    let refused = HistogramError::Parameters { bins, cutoff, height, width };
    let size =
        |value: i64, most: i64| usize::try_from(value).ok().filter(|&value| (1..=most as usize).contains(&value));
    let (Some(bins), Some(cutoff), Some(height), Some(width)) =
        (size(bins, 1024), size(cutoff, 255), size(height, 65535), size(width, 65535))
    else {
        return Err(refused);
    };
    events.check_layout()?;
    let n = events.len();
    let outside = |i: usize| usize::from(events.x(i)) >= width || usize::from(events.y(i)) >= height;
    if let Some(index) = (0..n).find(|&i| outside(i)) {
        return Err(HistogramError::OutsideSensor { index, x: events.x(index), y: events.y(index), width, height });
    }
    if let Some(index) = (1..n).find(|&i| events.t(i) < events.t(i - 1)) {
        return Err(HistogramError::Unsorted { index, previous: index - 1 });
    }
    let bytes = 2 * bins * height * width;
    if !has_room(bytes) {
        return Err(HistogramError::TooLarge { bins, width, height, bytes });
    }
    let mut out = vec![0u8; bytes];
    rvt_stacked_histogram(events, bins, cutoff as u8, height, width, &mut out);
    Ok(out)
}

/// RVT's stacked histogram of `events` (in time order) into `out`: `2 * bins * height *
/// width` bytes, zeroed by the caller.
///
/// ```
/// use astw_core::{rvt_stacked_histogram, EventsView};
/// let (x, y, t, p) = ([0u16, 1, 1], [0u16, 0, 0], [0i64, 5, 10], [1u8, 0, 1]);
/// let mut out = vec![0u8; 2 * 2 * 1 * 2];
/// rvt_stacked_histogram(&EventsView::from_slices(&x, &y, &t, &p), 2, 10, 1, 2, &mut out);
/// // t = 0 in bin 0, t = 5 and 10 in bin 1 (5 / 10 * 2 = 1), ON channels after the OFF ones.
/// assert_eq!(out, vec![0, 0, 0, 1, 1, 0, 0, 1]);
/// ```
pub fn rvt_stacked_histogram(
    events: &impl EventSource,
    bins: usize,
    cutoff: u8,
    height: usize,
    width: usize,
    out: &mut [u8],
) {
    assert_eq!(out.len(), 2 * bins * height * width, "out holds 2 * bins frames of height x width");
    if events.is_empty() {
        return;
    }
    let (first, last) = (events.t(0), events.t(events.len() - 1));
    let span = (last - first).max(1) as f32;
    let plane = height * width;
    for i in 0..events.len() {
        let normalized = (events.t(i) - first) as f32 / span * bins as f32;
        let bin = (normalized.floor() as usize).min(bins - 1);
        let channel = usize::from(events.p(i) > 0) * bins + bin;
        let index = channel * plane + usize::from(events.y(i)) * width + usize::from(events.x(i));
        out[index] = out[index].wrapping_add(1);
    }
    out.iter_mut().for_each(|value| *value = (*value).min(cutoff));
}
