//! Frames of a whole recording, rendered straight into one preallocated output: on one thread
//! from the streaming partitioner's ticks; on several from the recording grouped by patch,
//! each thread rendering runs of the windows the counting pass planned (or, when their
//! lookback grids are too large to keep, the windows the calling thread's clock hands out);
//! when every window's patches share one lookback (fixed windows, one patch), on any number
//! of threads from each planned window's own range of the stream; and frames of a live
//! stream ([`FrameStream`]).

use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};

use rayon::prelude::*;

use thiserror::Error;

use crate::represent::{check_room, renderer_for, Renderer, Representation, RepresentationError};
use crate::retrieval::buckets::Event;
use crate::retrieval::index::{Cursor, PatchIndex, RangeGroups};
use crate::retrieval::select::{Selection, GRIDS};
use crate::steps::{Reach, Steps, STEP_EVENTS};
use crate::window::Tick;
use crate::{threads_for, Cell, Config, ConfigError, EventSource, FrameDtype, Grid, InputError, Partitioner};

/// Bytes in a page.
pub(super) const PAGE_BYTES: usize = 4096;

/// Floats in a page.
pub(super) const PAGE_FLOATS: usize = PAGE_BYTES / std::mem::size_of::<f32>();

/// Windows waiting in each worker's queue: enough to ride out an uneven window, few enough
/// that a worker falling behind soon hands work back to the calling thread.
pub(super) const QUEUED: usize = 4;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum FramesError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(
        "requested time {time} (at[{position}]) is before the first tick {first}: no window \
         has ended yet; drop earlier times or pass an earlier t0"
    )]
    BeforeFirstTick { time: i64, position: usize, first: i64 },
    #[error("requested time {time} (at[{position}]) has no window: the stream is empty")]
    NoWindows { time: i64, position: usize },
    #[error("at must be non-decreasing for a stream: at[{position}] = {time} is below the time before it")]
    Unsorted { position: usize, time: i64 },
    #[error(
        "out= holds {capacity} frames, and this call may complete up to {most}: pass an out= of at least \
         {most} frames (a chunk completes at most one window per dt_min of its span, plus one), or push \
         shorter chunks"
    )]
    OutTooSmall { capacity: usize, most: usize },
    #[error("could not start {threads} rendering threads: {reason}")]
    Threads { threads: usize, reason: String },
    #[error(transparent)]
    Representation(#[from] RepresentationError),
}

/// Frames `(K, C, H, W)` row-major in `data`, and the `t_end` of the window behind each.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames<C = f32> {
    pub t_end: Vec<i64>,
    pub data: Vec<C>,
    pub frame_len: usize,
    /// Each frame's lookback grid `(gy, gx)`, row-major (filled by [`FrameStream`] only).
    pub lookback: Vec<i64>,
}

/// `T_k` of every window of the stream (runs the clock without rendering).
pub fn ticks(config: &Config, t0: Option<i64>, events: &impl EventSource) -> Result<Vec<i64>, FramesError> {
    let partitioner = Partitioner::clock_only(config.clone(), t0)?;
    partitioner.check(events)?;
    Ok(checked_ticks(partitioner, events)?)
}

/// [`ticks`] of a stream a clock-only `partitioner` has checked.
pub(super) fn checked_ticks(mut partitioner: Partitioner, events: &impl EventSource) -> Result<Vec<i64>, InputError> {
    let mut ticks = Vec::new();
    feed(&mut partitioner, events, |tick| ticks.push(tick.t_end))?;
    Ok(ticks)
}

/// Pushes checked `events` in steps, then flushes, handing every tick to `visit`; refused
/// where the buffer has no room to grow ([`Steps::step`]).
pub(super) fn feed(
    partitioner: &mut Partitioner,
    events: &impl EventSource,
    mut visit: impl FnMut(&Tick<'_>),
) -> Result<(), InputError> {
    let mut steps = Steps::checked(STEP_EVENTS);
    while steps.step(partitioner, events, &mut visit)? {}
    Ok(())
}

/// Writes a zero into each 4 KiB page of `out` (zeroed and untouched: fresh calloc'd or
/// NumPy memory) from its start, as long as `busy()`: the page faults that rendering would
/// take, taken ahead in time a thread would otherwise wait. Checks `busy` every 256 KiB.
///
/// ```
/// let mut out = vec![0.0f32; 1 << 20];
/// astw_core::prefault_while(&mut out, &|| true);
/// assert!(out.iter().all(|&value| value == 0.0));
/// ```
pub fn prefault_while(out: &mut [f32], busy: &(dyn Fn() -> bool + Sync)) {
    for pages in out.chunks_mut(64 * PAGE_FLOATS) {
        if !busy() {
            return;
        }
        pages.iter_mut().step_by(PAGE_FLOATS).for_each(|value| *value = 0.0);
    }
}

/// The requests from `*next` on (`count` in all, the `i`-th at `time(i)`, in time order)
/// that `tick` finds unanswered and before it: at the first tick only, those between
/// `t_start + dt_min` and a first tick that waited for its events (docs/algorithm.md). No
/// window ends by them; each takes an empty frame ending at `t_start` (`tick.t_prev`), never
/// a later window, which would hold events from after the requested time.
pub(super) fn before_first_tick(
    tick: &Tick<'_>,
    next: &mut usize,
    count: usize,
    time: impl Fn(usize) -> i64,
) -> std::ops::Range<usize> {
    let first = *next;
    while tick.index == 0 && *next < count && time(*next) < tick.t_end {
        *next += 1;
    }
    first..*next
}

mod plan;
mod render;
mod stream;
#[cfg(test)]
mod tests;

pub use plan::FramePlan;
use plan::*;
use render::*;
pub use stream::{FrameSlots, FrameStream};

/// The frames of a whole recording, or (`at`) for each requested time the frame of the latest
/// window with `t_end <= time`. `threads`: 1 partitions and renders on the calling thread, in
/// memory bounded like a stream's; n > 1 (0: one per core) groups the recording by patch once
/// (24 bytes per event, when that takes at most 1 GiB or no more than the frames; else one
/// thread renders) and renders the windows on n rayon threads (see [`FramePlan`]). Fixed
/// windows and a single patch need neither: each of their windows is one time range of the
/// stream, grouped by patch by the thread rendering it.
///
/// ```
/// use astw_core::{frames, Config, EventsView, Representation};
/// let config = Config::new(8, 8).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let events = EventsView::from_slices(&x, &y, &t, &p);
/// let out = frames(&config, None, &events, Representation::Count, None, 1).unwrap();
/// assert_eq!(out.t_end, vec![1_000, 109_800]);
/// assert_eq!(out.data.len(), 2 * 2 * 8 * 8);
/// ```
pub fn frames(
    config: &Config,
    t0: Option<i64>,
    events: &impl EventSource,
    representation: Representation,
    at: Option<&[i64]>,
    threads: usize,
) -> Result<Frames, FramesError> {
    // vec![0.0; n] is calloc: pages are zeroed by the OS when first touched, here while
    // the events are still being grouped, then by the rendering threads.
    let (plan, mut data) = FramePlan::new_preparing(
        config,
        t0,
        events,
        representation,
        FrameDtype::Float32,
        at,
        threads,
        |frames, frame_len, grouping| {
            let mut data = vec![0.0f32; frames * frame_len];
            prefault_while(&mut data, grouping);
            data
        },
    )?;
    let t_end = plan.render_into_zeroed(events, &mut data)?;
    Ok(Frames { t_end, data, frame_len: plan.frame_len(), lookback: Vec::new() })
}
