//! Representations: the frames networks take, computed straight from a window's per-patch
//! retrieval (no event arrays are materialized), each patch over its own window `[T - L, T)`.

use thiserror::Error;

use crate::dtype::Cell;
use crate::recycle::can_allocate;
use crate::retrieval::buckets::Event;
use crate::retrieval::select::Selection;
use crate::EventSource;

/// A frame kind of SPEC.md section 5. Output is `(channels, height, width)` float32.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Representation {
    /// 2 channels (OFF, ON): events per pixel.
    Count,
    /// 1 channel: 1 where a pixel has an event (the frame whose patch entropy ASTW maximizes).
    Binary,
    /// 2 channels (OFF, ON): `(t_last - (T - L) + 1) / L` of the pixel's latest event.
    TimeSurface,
    /// 2 channels (OFF, ON): `exp(-(T - t_last) / tau)` of the pixel's latest event in its
    /// patch's window (the decay of Tonic's `ToTimesurface`, over the window's events).
    ExpTimeSurface { tau: i64 },
    /// `bins` channels: signed events split linearly between two time bins (float64 sums).
    Voxel { bins: u32 },
    /// `2 * bins` channels (RVT's input): channel `p * bins + b`, counts clipped at `cutoff`.
    StackedHistogram { bins: u32, cutoff: u32 },
}

/// A representation request that cannot be met; the message says what is accepted.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RepresentationError {
    #[error(
        "unknown frame kind {0:?}; choose one of \"count\", \"binary\", \"time_surface\", \
         \"exp_time_surface\", \"voxel\", \"stacked_histogram\""
    )]
    UnknownKind(String),
    #[error("bins applies to \"voxel\" and \"stacked_histogram\" only, not to {0:?}")]
    BinsNotApplicable(String),
    #[error("bins must be between 1 and 1024, got {0}")]
    Bins(i64),
    #[error("cutoff must be >= 1, got {0}")]
    Cutoff(i64),
    #[error("tau must be >= 1 (time units), got {0}")]
    Tau(i64),
    #[error("tau applies to \"exp_time_surface\" only, not to {0:?}")]
    TauNotApplicable(String),
    #[error("\"exp_time_surface\" needs tau, its decay time (time units, µs by convention)")]
    TauMissing,
    #[error(
        "the frames would take at least {frames} x {frame_bytes} bytes, more than this machine can \
         allocate: sample fewer times with at=, use longer windows (dt_max) or fewer bins, or take \
         a live stream's frames a bounded batch at a time (FrameStream.batches)"
    )]
    TooLarge { frames: usize, frame_bytes: usize },
    #[error(
        "rendering one frame would take {frame_bytes} bytes, more than this machine can allocate: use \
         fewer bins or a kind with fewer channels, or crop the events to a smaller sensor"
    )]
    FrameTooLarge { frame_bytes: usize },
}

impl Representation {
    /// Parses the Python API's `kind`, `bins` (None = the kind's default), `cutoff` and `tau`
    /// (the exponential time surface's decay time).
    ///
    /// ```
    /// use astw_core::Representation;
    /// assert_eq!(Representation::parse("voxel", None, 10, None).unwrap(), Representation::Voxel { bins: 5 });
    /// assert_eq!(Representation::parse("stacked_histogram", Some(3), 4, None).unwrap().channels(), 6);
    /// assert_eq!(
    ///     Representation::parse("exp_time_surface", None, 10, Some(5_000)).unwrap(),
    ///     Representation::ExpTimeSurface { tau: 5_000 }
    /// );
    /// ```
    pub fn parse(kind: &str, bins: Option<i64>, cutoff: i64, tau: Option<i64>) -> Result<Self, RepresentationError> {
        match (kind, tau) {
            ("exp_time_surface", None) => return Err(RepresentationError::TauMissing),
            ("exp_time_surface", Some(tau)) if tau < 1 => return Err(RepresentationError::Tau(tau)),
            ("exp_time_surface", _) => {}
            (other, Some(_)) => return Err(RepresentationError::TauNotApplicable(other.to_string())),
            _ => {}
        }
        let check_bins = |default: i64| {
            let bins = bins.unwrap_or(default);
            if (1..=1024).contains(&bins) {
                Ok(bins as u32)
            } else {
                Err(RepresentationError::Bins(bins))
            }
        };
        let no_bins = |representation: Representation| match bins {
            Some(_) => Err(RepresentationError::BinsNotApplicable(kind.to_string())),
            None => Ok(representation),
        };
        if cutoff < 1 {
            return Err(RepresentationError::Cutoff(cutoff));
        }
        match kind {
            "count" => no_bins(Representation::Count),
            "binary" => no_bins(Representation::Binary),
            "time_surface" => no_bins(Representation::TimeSurface),
            "exp_time_surface" => no_bins(Representation::ExpTimeSurface { tau: tau.unwrap_or(1) }),
            "voxel" => Ok(Representation::Voxel { bins: check_bins(5)? }),
            "stacked_histogram" => Ok(Representation::StackedHistogram {
                bins: check_bins(10)?,
                cutoff: u32::try_from(cutoff).unwrap_or(u32::MAX),
            }),
            other => Err(RepresentationError::UnknownKind(other.to_string())),
        }
    }

    /// The name [`Representation::parse`] takes for it.
    ///
    /// ```
    /// assert_eq!(astw_core::Representation::Voxel { bins: 3 }.kind(), "voxel");
    /// ```
    pub fn kind(&self) -> &'static str {
        match self {
            Representation::Count => "count",
            Representation::Binary => "binary",
            Representation::TimeSurface => "time_surface",
            Representation::ExpTimeSurface { .. } => "exp_time_surface",
            Representation::Voxel { .. } => "voxel",
            Representation::StackedHistogram { .. } => "stacked_histogram",
        }
    }

    pub fn channels(&self) -> usize {
        match *self {
            Representation::Count | Representation::TimeSurface | Representation::ExpTimeSurface { .. } => 2,
            Representation::Binary => 1,
            Representation::Voxel { bins } => bins as usize,
            Representation::StackedHistogram { bins, .. } => 2 * bins as usize,
        }
    }
}

/// Renders windows of one sensor; holds the per-patch float64 scratch that voxel grids sum in,
/// so rendering allocates nothing per window.
#[derive(Debug, Clone)]
pub struct Renderer {
    pub representation: Representation,
    pub width: usize,
    pub height: usize,
    patch_size: usize,
    cols: usize,
    /// Voxel sums of one patch, `bins x patch_height x patch_width` (patches are clipped to
    /// the sensor, so a global patch needs no more than the sensor's size).
    scratch: Vec<f64>,
    scratch_height: usize,
    scratch_width: usize,
}

impl Renderer {
    pub fn new(representation: Representation, width: u32, height: u32, patch_size: u32) -> Self {
        let patch_size = patch_size.min(width.max(height)) as usize;
        let (bins, scratch_height, scratch_width) = Self::scratch_shape(representation, width, height, patch_size);
        Renderer {
            representation,
            width: width as usize,
            height: height as usize,
            patch_size,
            cols: (width as usize).div_ceil(patch_size),
            scratch: vec![0.0; bins * scratch_height * scratch_width],
            scratch_height,
            scratch_width,
        }
    }

    /// Bytes of the scratch [`Renderer::new`] allocates: one patch of float64 sums per voxel
    /// bin (a whole frame's worth for a single patch).
    pub fn scratch_bytes(representation: Representation, width: u32, height: u32, patch_size: u32) -> usize {
        let patch_size = patch_size.min(width.max(height)) as usize;
        let (bins, scratch_height, scratch_width) = Self::scratch_shape(representation, width, height, patch_size);
        bins * scratch_height * scratch_width * std::mem::size_of::<f64>()
    }

    /// Voxel bins, and the height and width of a patch's scratch.
    fn scratch_shape(
        representation: Representation,
        width: u32,
        height: u32,
        patch_size: usize,
    ) -> (usize, usize, usize) {
        let bins = match representation {
            Representation::Voxel { bins } => bins as usize,
            _ => 0,
        };
        (bins, patch_size.min(height as usize), patch_size.min(width as usize))
    }

    /// Floats in one frame: `channels * height * width`.
    pub fn frame_len(&self) -> usize {
        self.representation.channels() * self.height * self.width
    }

    /// Adds the window's events to `out`, which must be zeroed and [`Renderer::frame_len`] long.
    pub fn render<C: Cell>(&mut self, selection: &Selection<'_>, out: &mut [C]) {
        self.render_noting(selection, out, |_| {});
    }

    /// [`Renderer::render`] that calls `wrote(patch)` for each patch it wrote to (those with
    /// events), so that a reused frame can be cleared patch by patch ([`Renderer::clear`]).
    pub fn render_noting<C: Cell>(&mut self, selection: &Selection<'_>, out: &mut [C], mut wrote: impl FnMut(u32)) {
        assert_eq!(out.len(), self.frame_len(), "frame buffer of the wrong size");
        for patch in 0..selection.lookback().len() {
            let events = selection.patch_events(patch);
            if events.is_empty() {
                continue;
            }
            wrote(patch as u32);
            let (since, lookback) = (selection.since(patch), selection.lookback()[patch]);
            match self.representation {
                Representation::Voxel { bins } => self.voxel_patch(events, patch, since, lookback, bins as usize, out),
                _ => self.render_run(events.iter().copied(), since, lookback, out),
            }
        }
    }

    /// True if a window whose patches share one lookback can be rendered from its events in
    /// stream order ([`Renderer::render_stream`]): every representation but the voxel grid,
    /// whose sums go patch by patch through a scratch.
    pub(crate) fn renders_in_stream_order(&self) -> bool {
        !matches!(self.representation, Representation::Voxel { .. })
    }

    /// [`Renderer::render`] of the window `[since, since + lookback)` of every patch, whose
    /// events are `events[range]` (checked, in time order), without grouping them by patch:
    /// the frames are the same, since each pixel still meets its events in time order and
    /// nothing else depends on the order (see [`Renderer::renders_in_stream_order`]).
    pub(crate) fn render_stream<C: Cell>(
        &self,
        events: &impl EventSource,
        range: std::ops::Range<usize>,
        (since, lookback): (i64, i64),
        out: &mut [C],
    ) {
        assert!(self.renders_in_stream_order() && out.len() == self.frame_len(), "a stream-order frame");
        let event = |i| Event {
            t: events.t(i),
            global: i as u64,
            x: events.x(i),
            y: events.y(i),
            p: u8::from(events.p(i) > 0),
        };
        self.render_run(range.map(event), since, lookback, out);
    }

    /// Adds one run of events of the window `[since, since + lookback)`, in time order, to
    /// `out` (any representation but the voxel grid).
    fn render_run<C: Cell>(&self, events: impl Iterator<Item = Event>, since: i64, lookback: i64, out: &mut [C]) {
        let plane = self.height * self.width;
        let width = self.width;
        let pixel = |x: u16, y: u16| usize::from(y) * width + usize::from(x);
        match self.representation {
            Representation::Count => {
                for event in events {
                    out[usize::from(event.p) * plane + pixel(event.x, event.y)].increment();
                }
            }
            Representation::Binary => {
                for event in events {
                    out[pixel(event.x, event.y)].store(1.0);
                }
            }
            Representation::TimeSurface => {
                // In time order: the last value written at a pixel is its latest event's.
                for event in events {
                    out[usize::from(event.p) * plane + pixel(event.x, event.y)]
                        .store(((event.t - since + 1) as f64 / lookback as f64) as f32);
                }
            }
            Representation::ExpTimeSurface { tau } => {
                // exp(-(T - t) / tau), T = since + lookback; in time order, the latest wins.
                let (end, tau) = (since + lookback, tau as f64);
                for event in events {
                    out[usize::from(event.p) * plane + pixel(event.x, event.y)]
                        .store((-((end - event.t) as f64) / tau).exp() as f32);
                }
            }
            Representation::StackedHistogram { bins, cutoff } => {
                let cutoff = cutoff as f32;
                // b = (bins * (t - (T - L))) // L in integers: in i64 when the product
                // cannot overflow (any lookback below 2^53), else in i128.
                let bin = |t: i64| match lookback <= i64::MAX / 1024 {
                    true => (i64::from(bins) * (t - since) / lookback) as usize,
                    false => (i128::from(bins) * i128::from(t - since) / i128::from(lookback)) as usize,
                };
                for event in events {
                    let channel = usize::from(event.p) * bins as usize + bin(event.t);
                    out[channel * plane + pixel(event.x, event.y)].increment_to(cutoff);
                }
            }
            Representation::Voxel { .. } => unreachable!("voxel grids render patch by patch"),
        }
    }

    /// Zeroes what [`Renderer::render_noting`] wrote into `out`: the pixels of the patches
    /// `wrote`, in every channel (all of `out` when that is most of it).
    pub fn clear<C: Cell>(&self, out: &mut [C], wrote: &[u32]) {
        let (s, width, plane) = (self.patch_size, self.width, self.height * self.width);
        let patches = self.cols * self.height.div_ceil(s);
        if 2 * wrote.len() >= patches {
            out.fill(C::default());
            return;
        }
        for channel in out.chunks_exact_mut(plane) {
            for &patch in wrote {
                let (left, top) = ((patch as usize % self.cols) * s, (patch as usize / self.cols) * s);
                let (right, bottom) = ((left + s).min(width), (top + s).min(self.height));
                for row in top..bottom {
                    channel[row * width + left..row * width + right].fill(C::default());
                }
            }
        }
    }

    /// One patch of a voxel grid: sums in float64 over the patch's pixels, then stores float32.
    fn voxel_patch<C: Cell>(
        &mut self,
        events: &[Event],
        patch: usize,
        since: i64,
        lookback: i64,
        bins: usize,
        out: &mut [C],
    ) {
        let (s, plane, width) = (self.patch_size, self.height * self.width, self.width);
        let (left, top) = ((patch % self.cols) * s, (patch / self.cols) * s);
        let (sw, area) = (self.scratch_width, self.scratch_height * self.scratch_width);
        let lookback = lookback as f64;
        let scratch = &mut self.scratch;
        for event in events {
            let local = (usize::from(event.y) - top) * sw + (usize::from(event.x) - left);
            let sign = if event.p > 0 { 1.0 } else { -1.0 };
            let tau = (bins - 1) as f64 * (event.t - since) as f64 / lookback;
            let b = tau.floor();
            let weight = tau - b;
            let b = b as usize;
            scratch[b * area + local] += sign * (1.0 - weight);
            if b + 1 < bins {
                scratch[(b + 1) * area + local] += sign * weight;
            }
        }
        // Only the patch's own pixels: every other patch writes its own.
        let (rows, cols) = ((self.height - top).min(s), (width - left).min(s));
        if events.len() < rows * cols {
            // Fewer events than pixels (most patches of short windows): only their pixels.
            // A pixel met again adds its cell, zeroed by the first visit, to a value that
            // was added to zero: both additions are exact, so the result is the same float
            // as the store below (a sum started from +0.0 is never -0.0).
            for event in events {
                let (x, y) = (usize::from(event.x), usize::from(event.y));
                let local = (y - top) * sw + (x - left);
                for b in 0..bins {
                    let cell = &mut scratch[b * area + local];
                    out[b * plane + y * width + x].add(*cell as f32);
                    *cell = 0.0;
                }
            }
            return;
        }
        for b in 0..bins {
            for row in 0..rows {
                for col in 0..cols {
                    let cell = &mut scratch[b * area + row * sw + col];
                    out[b * plane + (top + row) * width + left + col].store(*cell as f32);
                    *cell = 0.0;
                }
            }
        }
    }
}

/// A renderer for frames of `representation` with `cell_bytes` per value, refused when its
/// scratch or one frame could not be allocated (`None`: the frames are the caller's, only the
/// scratch is checked).
pub(crate) fn renderer_for(
    representation: Representation,
    (width, height, patch_size): (u32, u32, u32),
    cell_bytes: Option<usize>,
) -> Result<Renderer, RepresentationError> {
    let scratch = Renderer::scratch_bytes(representation, width, height, patch_size);
    check_room(1, scratch)?;
    let renderer = Renderer::new(representation, width, height, patch_size);
    if let Some(cell_bytes) = cell_bytes {
        check_room(1, renderer.frame_len() * cell_bytes)?;
    }
    Ok(renderer)
}

/// Refuses `frames` frames of `frame_bytes` each that could not be allocated.
pub(crate) fn check_room(frames: usize, frame_bytes: usize) -> Result<(), RepresentationError> {
    match can_allocate(frames, frame_bytes) {
        true => Ok(()),
        // Where one does not fit, fewer frames or shorter batches would not help.
        false if frames == 1 => Err(RepresentationError::FrameTooLarge { frame_bytes }),
        false => Err(RepresentationError::TooLarge { frames, frame_bytes }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Voxel frames equal float64 sums per cell in time order, stored as float32, bit for bit,
    /// whether a patch has fewer events than pixels (only their pixels are stored, some met
    /// several times) or more (the whole patch is).
    #[test]
    fn voxel_frames_equal_time_ordered_float64_sums_in_sparse_and_dense_patches() {
        let (width, height, bins, t_end, lookback) = (8usize, 8usize, 4usize, 1_000i64, 700i64);
        let since = t_end - lookback;
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move |modulus: u64| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) % modulus
        };
        // Patches of 4 x 4: patch 0 gets 5 events on 3 pixels, patch 3 gets 40, the others none.
        let mut events = Vec::new();
        for (patch, count, pixels) in [(0usize, 5, 3u64), (3, 40, 16)] {
            let (left, top) = ((patch % 2) * 4, (patch / 2) * 4);
            let mut t = since;
            for i in 0..count {
                t += next(17) as i64;
                let pixel = next(pixels) as usize;
                let (x, y) = ((left + pixel % 4) as u16, (top + pixel / 4) as u16);
                events.push(Event { t, global: i, x, y, p: (next(2)) as u8 });
            }
        }
        let (starts, ends) = ([0, 5, 5, 5], [5, 5, 5, 45]);
        let lookbacks = [lookback; 4];
        let selection = Selection::of_ranges(&starts, &ends, &events, &lookbacks, t_end, (0, 45));
        let mut out = vec![0.0f32; bins * width * height];
        Renderer::new(Representation::Voxel { bins: bins as u32 }, 8, 8, 4).render(&selection, &mut out);
        let mut sums = vec![0.0f64; bins * width * height];
        for event in &events {
            let pixel = usize::from(event.y) * width + usize::from(event.x);
            let sign = if event.p > 0 { 1.0 } else { -1.0 };
            let tau = (bins - 1) as f64 * (event.t - since) as f64 / lookback as f64;
            let b = tau.floor();
            sums[b as usize * width * height + pixel] += sign * (1.0 - (tau - b));
            if (b as usize) + 1 < bins {
                sums[(b as usize + 1) * width * height + pixel] += sign * (tau - b);
            }
        }
        let expected: Vec<u32> = sums.iter().map(|&sum| (sum as f32).to_bits()).collect();
        assert_eq!(out.iter().map(|value| value.to_bits()).collect::<Vec<_>>(), expected);
        assert!(out.iter().filter(|&&value| value != 0.0).count() > 10);
    }
}
