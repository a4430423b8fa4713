//! RVT's stacked histogram (its `StackedHistogram` in fast mode), to the bit: the baseline a
//! user checks a pipeline against before comparing ASTW with it.
//!
//! Events are binned by `floor(float32(t - t_first) / float32(max(t_last - t_first, 1)) *
//! float32(bins))`, clamped to `bins - 1`, all in float32 as PyTorch computes it; polarities
//! below 0 count as 0. Counts accumulate in uint8 and wrap past 255 (RVT's overflow, which only
//! hot pixels reach), then are clipped at `cutoff` (at most 255). Channel `p * bins + b`.

use crate::EventSource;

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
