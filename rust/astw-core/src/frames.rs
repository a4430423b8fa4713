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

use crate::index::{Cursor, PatchIndex, RangeGroups};
use crate::recycle::can_allocate;
use crate::represent::{Renderer, Representation};
use crate::select::{Selection, GRIDS};
use crate::store::Event;
use crate::steps::{Steps, STEP_EVENTS};
use crate::window::Tick;
use crate::{Config, ConfigError, EventSource, Grid, InputError, Partitioner};

/// Floats in a 4 KiB page.
const PAGE_FLOATS: usize = 4096 / std::mem::size_of::<f32>();

/// Windows waiting in each worker's queue: enough to ride out an uneven window, few enough
/// that a worker falling behind soon hands work back to the calling thread.
const QUEUED: usize = 4;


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
    #[error("could not start {threads} rendering threads: {reason}")]
    Threads { threads: usize, reason: String },
    #[error(
        "the frames would take at least {frames} x {frame_bytes} bytes, more than this machine can \
         allocate: sample fewer times with at=, or use longer windows (dt_max) or fewer bins"
    )]
    TooLarge { frames: usize, frame_bytes: usize },
}

/// Frames `(K, C, H, W)` row-major in `data`, and the `t_end` of the window behind each.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    pub t_end: Vec<i64>,
    pub data: Vec<f32>,
    pub frame_len: usize,
    /// Each frame's lookback grid `(gy, gx)`, row-major (filled by [`FrameStream`] only).
    pub lookback: Vec<i64>,
}

/// `T_k` of every window of the stream (runs the clock without rendering).
pub fn ticks(config: &Config, t0: Option<i64>, events: &impl EventSource) -> Result<Vec<i64>, FramesError> {
    let partitioner = Partitioner::clock_only(config.clone(), t0)?;
    partitioner.check(events)?;
    Ok(checked_ticks(partitioner, events))
}

/// [`ticks`] of a stream a clock-only `partitioner` has checked.
fn checked_ticks(mut partitioner: Partitioner, events: &impl EventSource) -> Vec<i64> {
    let mut ticks = Vec::new();
    feed(&mut partitioner, events, |tick| ticks.push(tick.t_end));
    ticks
}

/// Pushes checked `events` in steps, then flushes, handing every tick to `visit`.
fn feed(partitioner: &mut Partitioner, events: &impl EventSource, mut visit: impl FnMut(&Tick<'_>)) {
    let mut steps = Steps::checked(STEP_EVENTS);
    while steps.step(partitioner, events, &mut visit) {}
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

/// The slots a window's frame goes to: rendered into the first, copied into the others
/// (repeated requested times).
struct Targets<'a> {
    first: &'a mut [f32],
    copies: Vec<&'a mut [f32]>,
}

impl Targets<'_> {
    /// `prefault`: write one zero per 4 KiB page of the (calloc-zeroed, untouched) slot before
    /// rendering. With several rendering threads, a first read (`+= 1`) maps the shared zero
    /// page and the write after it copies the page and shoots down every thread's TLB entry;
    /// writing first maps each page once, without the shootdown (and one write per page, not
    /// a memset, leaves the zeroing to the kernel's fault alone). Alone, reading lazily
    /// touches fewer pages; and a window with fewer events than its frame has pages is not
    /// prefaulted either, since most of its pages would otherwise never be touched (sparse
    /// frames keep their untouched pages out of memory).
    fn render(self, renderer: &mut Renderer, selection: &Selection<'_>, prefault: bool) {
        if prefault && selection.count() >= self.first.len() / PAGE_FLOATS {
            self.first.iter_mut().step_by(PAGE_FLOATS).for_each(|value| *value = 0.0);
        }
        renderer.render(selection, self.first);
        for copy in self.copies {
            copy.copy_from_slice(self.first);
        }
    }
}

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
    let (plan, mut data) =
        FramePlan::new_preparing(config, t0, events, representation, at, threads, |frames, frame_len, grouping| {
            let mut data = vec![0.0f32; frames * frame_len];
            prefault_while(&mut data, grouping);
            data
        })?;
    let t_end = plan.render_into_zeroed(events, &mut data)?;
    Ok(Frames { t_end, data, frame_len: plan.frame_len(), lookback: Vec::new() })
}

/// A checked [`frames`] request whose output size is known before anything is rendered, so
/// the caller can allocate the output where it wants it (the Python binding: in NumPy, whose
/// allocator asks the kernel for huge pages and so takes 512 times fewer page faults).
///
/// ```
/// use astw_core::{Config, EventsView, FramePlan, Representation};
/// let config = Config::new(8, 8).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let events = EventsView::from_slices(&x, &y, &t, &p);
/// let plan = FramePlan::new(&config, None, &events, Representation::Binary, Some(&[1_500]), 1).unwrap();
/// let mut out = vec![0.0f32; plan.len() * plan.frame_len()];
/// assert_eq!(plan.render_into_zeroed(&events, &mut out).unwrap(), vec![1_000]);
/// assert_eq!(out.iter().sum::<f32>(), 1.0);
/// ```
#[derive(Debug)]
pub struct FramePlan {
    config: Config,
    t0: Option<i64>,
    renderer: Renderer,
    /// The requested times (every tick's `t_end` without `at`), and their positions in time order.
    times: Vec<i64>,
    order: Vec<usize>,
    /// Rendering threads, and (more than one) how they find a window's events.
    threads: usize,
    grouping: Option<Grouping>,
    /// With a grouping, and lookback grids small beside the frames (at most a quarter of
    /// their bytes, as run-length codes): the windows to render, kept by the counting pass,
    /// so that rendering needs no second run of the clock and every thread renders.
    windows: Option<Vec<Planned>>,
}

/// How the rendering threads find a window's events.
#[derive(Debug)]
enum Grouping {
    /// In the recording grouped by patch once (24 bytes per event).
    Index(PatchIndex),
    /// Every window's patches share one lookback (fixed windows, or one patch): in the
    /// window's own range of the stream, grouped by patch by the thread rendering it.
    Ranges(Grid),
}

impl Grouping {
    /// A rendering thread's finder, for windows ending at `t_end` or later.
    fn finder<'a, S: EventSource>(&'a self, events: &'a S, t_end: i64) -> Finder<'a, S> {
        match self {
            Grouping::Index(index) => Finder::Index(Cursor::at(index, t_end), index),
            Grouping::Ranges(grid) => Finder::Ranges(RangeGroups::new(events, grid)),
        }
    }
}

/// One rendering thread's way to the events of its windows, taken in time order.
enum Finder<'a, S> {
    Index(Cursor, &'a PatchIndex),
    Ranges(RangeGroups<'a, S>),
}

impl<S: EventSource> Finder<'_, S> {
    fn select<'b>(&'b mut self, lookback: &'b [i64], t_end: i64) -> Selection<'b> {
        match self {
            Finder::Index(cursor, index) => cursor.select(index, lookback, t_end),
            Finder::Ranges(ranges) => ranges.select(lookback, t_end),
        }
    }
}

/// A window some requested times take: its end, its lookback grid as runs of equal values
/// (`(count, lookback)`: most patches of a window share a few values, the clamps, or the one
/// window of fixed windows), and which of the plan's time-ordered requests it answers
/// (`order[answers]`).
#[derive(Debug, PartialEq)]
struct Planned {
    t_end: i64,
    lookback: Vec<(u32, i64)>,
    answers: std::ops::Range<usize>,
}

impl Planned {
    fn new(t_end: i64, grid: impl IntoIterator<Item = i64>, answers: std::ops::Range<usize>) -> Self {
        let mut lookback: Vec<(u32, i64)> = Vec::new();
        for value in grid {
            match lookback.last_mut() {
                Some((count, last)) if *last == value && *count < u32::MAX => *count += 1,
                _ => lookback.push((1, value)),
            }
        }
        Planned { t_end, lookback, answers }
    }

    /// A window whose `patches` all have `lookback` (in O(1), whatever the grid's size).
    fn uniform(t_end: i64, patches: usize, lookback: i64, answers: std::ops::Range<usize>) -> Self {
        let mut runs = Vec::new();
        let mut left = patches;
        while left > 0 {
            let count = left.min(u32::MAX as usize);
            runs.push((count as u32, lookback));
            left -= count;
        }
        Planned { t_end, lookback: runs, answers }
    }

    /// Whether every patch has the same lookback.
    fn is_uniform(&self) -> bool {
        self.lookback.windows(2).all(|pair| pair[0].1 == pair[1].1)
    }

    /// The lookback grid, into `grid`.
    fn lookback_into(&self, grid: &mut Vec<i64>) {
        grid.clear();
        for &(count, value) in &self.lookback {
            grid.extend(std::iter::repeat_n(value, count as usize));
        }
    }

    /// Bytes the plan holds for this window.
    fn bytes(&self) -> usize {
        self.lookback.len() * std::mem::size_of::<(u32, i64)>()
    }
}

/// The requests (positions into `order`, from `*next` on) that a window answers: those with
/// `t_end <= time < t_next` (its tick's next), or all that are left for the `last` window.
fn answered(last: bool, t_next: i64, times: &[i64], order: &[usize], next: &mut usize) -> std::ops::Range<usize> {
    let first = *next;
    while *next < order.len() && (last || times[order[*next]] < t_next) {
        *next += 1;
    }
    first..*next
}

impl FramePlan {
    /// Checks the config, the events and the requested times; without `at`, runs the clock
    /// once to count the windows. With several `threads`, runs the clock in any case (keeping
    /// the lookback grid of each window to render) while a second thread groups the events
    /// by patch. Fixed windows (`dt_min == dt_max`) are planned in closed form instead, and
    /// they and a single patch need no grouping (see [`frames`]).
    pub fn new(
        config: &Config,
        t0: Option<i64>,
        events: &impl EventSource,
        representation: Representation,
        at: Option<&[i64]>,
        threads: usize,
    ) -> Result<Self, FramesError> {
        Self::new_preparing(config, t0, events, representation, at, threads, |_, _, _| ()).map(|(plan, ())| plan)
    }

    /// [`FramePlan::new`], calling `prepare(frames, frame_len, grouping)` on the calling
    /// thread once the frames are counted, while the second thread may still be grouping
    /// the events (`grouping()` says whether it still is): the time to allocate the output
    /// and fault it in with [`prefault_while`], otherwise spent waiting. Its result comes
    /// back beside the plan.
    ///
    /// ```
    /// use astw_core::{prefault_while, Config, EventsView, FramePlan, Representation};
    /// let config = Config::new(8, 8).unwrap();
    /// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
    /// let events = EventsView::from_slices(&x, &y, &t, &p);
    /// let (plan, mut out) = FramePlan::new_preparing(&config, None, &events, Representation::Count, None, 2, |frames, frame_len, grouping| {
    ///     let mut out = vec![0.0f32; frames * frame_len];
    ///     prefault_while(&mut out, grouping);
    ///     out
    /// }).unwrap();
    /// assert_eq!(plan.render_into_zeroed(&events, &mut out).unwrap(), vec![1_000, 109_800]);
    /// ```
    #[allow(clippy::too_many_arguments)]
    pub fn new_preparing<R>(
        config: &Config,
        t0: Option<i64>,
        events: &impl EventSource,
        representation: Representation,
        at: Option<&[i64]>,
        threads: usize,
        prepare: impl FnOnce(usize, usize, &(dyn Fn() -> bool + Sync)) -> R,
    ) -> Result<(Self, R), FramesError> {
        let partitioner = Partitioner::clock_only(config.clone(), t0)?;
        partitioner.check(events)?;
        if let Some(times) = at {
            check_first_time(config, t0, events, times)?;
        }
        let threads = if threads == 0 { rayon::current_num_threads() } else { threads };
        let grid = Grid::new(config);
        let renderer = renderer_for(representation, config.width, config.height, config.patch_size)?;
        let frame_bytes = renderer.frame_len() * std::mem::size_of::<f32>();
        check_room(fewest_frames(config, t0, events, at), frame_bytes)?;
        // Windows whose patches all share one lookback need no grouping of the whole recording.
        let uniform = config.dt_min == config.dt_max || grid.patches() == 1;
        let indexed = threads > 1 && !uniform && grouping_fits(config, t0, events, at, frame_bytes, GROUPING_ALLOWANCE);
        let (times, order, grouping, windows, prepared) = std::thread::scope(|scope| {
            // The index is built beside the counting pass (or after it, if no thread starts).
            let building =
                indexed.then(|| std::thread::Builder::new().spawn_scoped(scope, || PatchIndex::new(events, &grid)));
            let (times, order, windows) = if let Some(fixed) = fixed_windows(config, t0, events, at) {
                fixed
            } else if indexed || uniform {
                planned_windows(partitioner, events, at, frame_bytes / 4)
            } else {
                let times = match at {
                    Some(times) => times.to_vec(),
                    // Every window: one clock-only pass first, so the output is allocated once, exactly.
                    None => checked_ticks(partitioner, events),
                };
                let order = time_order(&times);
                (times, order, None)
            };
            let running = building.as_ref().and_then(|started| started.as_ref().ok());
            let prepared =
                prepare(times.len(), renderer.frame_len(), &|| running.is_some_and(|handle| !handle.is_finished()));
            let grouping = match building {
                Some(Ok(building)) => {
                    Some(Grouping::Index(building.join().expect("grouping checked events does not panic")))
                }
                Some(Err(_)) => Some(Grouping::Index(PatchIndex::new(events, &grid))),
                // The config says every lookback is uniform; the ranges rest on it, so each
                // planned window is checked (if one were not, one thread renders).
                None if windows.as_ref().is_some_and(|kept| kept.iter().all(Planned::is_uniform)) => {
                    Some(Grouping::Ranges(Grid::new(config)))
                }
                None => None,
            };
            (times, order, grouping, windows, prepared)
        });
        // No more threads than frames to render: each would start, take its renderer and find nothing.
        let threads = threads.min(times.len()).max(1);
        Ok((FramePlan { config: config.clone(), t0, renderer, times, order, threads, grouping, windows }, prepared))
    }

    /// Frames the request makes (`K`).
    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Floats in one frame (`C * H * W`).
    pub fn frame_len(&self) -> usize {
        self.renderer.frame_len()
    }

    /// Renders the frames into `out` (`len() * frame_len()` floats, all zero on entry: the
    /// renderers accumulate) and returns each frame's `t_end`. `events` must be the ones the
    /// plan was made from; where they are read again (one thread, lookbacks too large to
    /// keep, or windows found in the stream's ranges) they are checked again, cheaply, since
    /// a mismatch would be silent.
    pub fn render_into_zeroed(&self, events: &impl EventSource, out: &mut [f32]) -> Result<Vec<i64>, FramesError> {
        assert_eq!(out.len(), self.len() * self.frame_len(), "out holds len() frames of frame_len() floats");
        let mut t_end = vec![0i64; self.len()];
        let mut slots: Vec<Option<&mut [f32]>> = out.chunks_mut(self.frame_len()).map(Some).collect();
        let order = &self.order;
        // The slots of the requests `order[answers]`: a window's frame, then its repeats.
        let mut targets = |answers: std::ops::Range<usize>, end: i64| -> Option<Targets<'_>> {
            let mut slots = order[answers].iter().map(|&position| {
                t_end[position] = end;
                slots[position].take().expect("each slot once")
            });
            let first = slots.next()?;
            Some(Targets { first, copies: slots.collect() })
        };
        match (&self.grouping, &self.windows) {
            (Some(grouping), Some(windows)) => {
                if let Grouping::Ranges(_) = grouping {
                    Partitioner::clock_only(self.config.clone(), self.t0)?.check(events)?;
                }
                let jobs = windows
                    .iter()
                    .filter_map(|window| Some((targets(window.answers.clone(), window.t_end)?, window)))
                    .collect();
                render_planned(jobs, self.renderer.clone(), self.threads, grouping, events)?;
            }
            (grouping, _) => {
                let mut next = 0;
                let targets_of = |tick: &Tick<'_>| {
                    targets(answered(tick.last, tick.t_next, &self.times, order, &mut next), tick.t_end)
                };
                let mut partitioner = match grouping {
                    Some(_) => Partitioner::clock_only(self.config.clone(), self.t0)?,
                    None => Partitioner::new(self.config.clone(), self.t0)?,
                };
                partitioner.check(events)?;
                match grouping {
                    Some(grouping) => render_parallel(
                        &mut partitioner,
                        events,
                        self.renderer.clone(),
                        self.threads,
                        grouping,
                        targets_of,
                    )?,
                    None => render_here(&mut partitioner, events, self.renderer.clone(), targets_of),
                }
            }
        }
        Ok(t_end)
    }
}

/// Bytes the grouped recording may take whatever the frames' size.
const GROUPING_ALLOWANCE: usize = 1 << 30;

/// Whether the recording grouped by patch (24 bytes per event) is worth holding: within
/// `allowance` bytes, or no larger than the frames themselves (at least one window per
/// `dt_max` of the stream without `at`). A larger recording renders on one thread, in memory
/// bounded like a stream's.
fn grouping_fits(
    config: &Config,
    t0: Option<i64>,
    events: &impl EventSource,
    at: Option<&[i64]>,
    frame_bytes: usize,
    allowance: usize,
) -> bool {
    let grouped = events.len().saturating_mul(std::mem::size_of::<Event>());
    grouped <= allowance || grouped <= fewest_frames(config, t0, events, at).saturating_mul(frame_bytes)
}

/// The fewest frames a request makes: one per requested time, else at least one window per
/// `dt_max` of the stream (no step is longer).
fn fewest_frames(config: &Config, t0: Option<i64>, events: &impl EventSource, at: Option<&[i64]>) -> usize {
    match at {
        Some(times) => times.len(),
        None if events.is_empty() => 0,
        None => {
            let span = events.t(events.len() - 1).saturating_sub(t0.unwrap_or(events.t(0)));
            usize::try_from(span / config.dt_max).unwrap_or(0).saturating_add(1)
        }
    }
}

/// Refuses, before any work, a request whose frames cannot be allocated (see
/// [`can_allocate`]).
/// A renderer of `representation` on `config`'s sensor, refused when its scratch or one frame
/// could not be allocated (a huge sensor, or many voxel bins over a single patch).
pub(crate) fn renderer_for(
    representation: Representation,
    width: u32,
    height: u32,
    patch_size: u32,
) -> Result<Renderer, FramesError> {
    let scratch = Renderer::scratch_bytes(representation, width, height, patch_size);
    check_room(1, scratch)?;
    let renderer = Renderer::new(representation, width, height, patch_size);
    check_room(1, renderer.frame_len() * std::mem::size_of::<f32>())?;
    Ok(renderer)
}

pub(crate) fn check_room(frames: usize, frame_bytes: usize) -> Result<(), FramesError> {
    match can_allocate(frames, frame_bytes) {
        true => Ok(()),
        false => Err(FramesError::TooLarge { frames, frame_bytes }),
    }
}

/// A requested time before the first tick can never be answered (nor any time, without events
/// or `t0`); the error names the earliest such time.
fn check_first_time(
    config: &Config,
    t0: Option<i64>,
    events: &impl EventSource,
    times: &[i64],
) -> Result<(), FramesError> {
    let Some((position, &time)) = times.iter().enumerate().min_by_key(|&(_, &time)| time) else { return Ok(()) };
    match t0.or_else(|| (!events.is_empty()).then(|| events.t(0))) {
        None => Err(FramesError::NoWindows { time, position }),
        Some(start) if time < start + config.dt_min => {
            Err(FramesError::BeforeFirstTick { time, position, first: start + config.dt_min })
        }
        _ => Ok(()),
    }
}

/// Partitions and renders on the calling thread, each frame straight from its tick.
fn render_here<'a>(
    partitioner: &mut Partitioner,
    events: &impl EventSource,
    mut renderer: Renderer,
    mut targets_of: impl FnMut(&Tick<'_>) -> Option<Targets<'a>>,
) {
    feed(partitioner, events, |tick| {
        if let Some(targets) = targets_of(tick) {
            targets.render(&mut renderer, &tick.selection, false);
        }
    });
}

/// A window for a worker: its slots, and what a [`Cursor`] needs to find its events.
struct Job<'a> {
    targets: Targets<'a>,
    t_end: i64,
    lookback: Vec<i64>,
}

impl Job<'_> {
    fn render<S: EventSource>(self, renderer: &mut Renderer, finder: &mut Finder<'_, S>) {
        self.targets.render(renderer, &finder.select(&self.lookback, self.t_end), true);
        GRIDS.give(self.lookback);
    }
}

/// Requests' positions sorted by time (stable: equal times keep their order).
fn time_order(times: &[i64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..times.len()).collect();
    order.sort_by_key(|&position| times[position]);
    order
}

/// A counting pass's result: the requested times (every window's `t_end` without `at`),
/// their time order, and the windows to render if kept.
type Plan = (Vec<i64>, Vec<usize>, Option<Vec<Planned>>);

/// Runs the clock over checked `events` once, keeping each window some request takes (every
/// window without `at`) while their lookback grids stay within `budget` bytes per frame on
/// average; returns the requested times, their time order and those windows (None past the
/// budget: rendering then runs the clock again).
fn planned_windows(mut partitioner: Partitioner, events: &impl EventSource, at: Option<&[i64]>, budget: usize) -> Plan {
    let mut windows = Some(Vec::new());
    let (mut kept, mut allowed) = (0, 0);
    let mut keep = |tick: &Tick<'_>, answers: std::ops::Range<usize>| {
        let Some(planned) = windows.as_mut().filter(|_| !answers.is_empty()) else { return };
        allowed += budget * answers.len();
        let window = Planned::new(tick.t_end, tick.lookback.iter().copied(), answers);
        kept += window.bytes();
        if kept > allowed {
            windows = None;
        } else {
            planned.push(window);
        }
    };
    match at {
        Some(times) => {
            let order = time_order(times);
            let mut next = 0;
            feed(&mut partitioner, events, |tick| {
                keep(tick, answered(tick.last, tick.t_next, times, &order, &mut next))
            });
            (times.to_vec(), order, windows)
        }
        None => {
            let mut times = Vec::new();
            feed(&mut partitioner, events, |tick| {
                keep(tick, times.len()..times.len() + 1);
                times.push(tick.t_end);
            });
            let order = (0..times.len()).collect();
            (times, order, windows)
        }
    }
}

/// The windows [`planned_windows`] would keep for fixed windows (`dt_min == dt_max`), in
/// closed form, without running the clock: then `G = dt_max` whatever the density and every
/// step is `dt`, so `T_k = t_start + (k + 1) dt`, every lookback is `dt`, and the last window
/// is the first with `T_k` past the last event. None for any other config, for no events, or
/// where a time would leave i64 (the clock then decides).
fn fixed_windows(config: &Config, t0: Option<i64>, events: &impl EventSource, at: Option<&[i64]>) -> Option<Plan> {
    let dt = config.dt_max;
    if config.dt_min != dt || events.is_empty() {
        return None;
    }
    let t_start = t0.unwrap_or(events.t(0));
    let count = usize::try_from(events.t(events.len() - 1).checked_sub(t_start)? / dt).ok()?.checked_add(1)?;
    let tick = |k: usize| i64::try_from(k).ok()?.checked_add(1)?.checked_mul(dt)?.checked_add(t_start);
    tick(count)?; // the last window's t_next, the latest time computed
    let patches = config.grid_shape().0 * config.grid_shape().1;
    let window = |k: usize, answers| Planned::uniform(tick(k).expect("checked"), patches, dt, answers);
    Some(match at {
        None => {
            let times: Vec<i64> = (0..count).map(|k| tick(k).expect("checked")).collect();
            (times, (0..count).collect(), Some((0..count).map(|k| window(k, k..k + 1)).collect()))
        }
        Some(times) => {
            // Time `time` (at or after the first tick, as checked) takes window
            // k = (time - t_start) / dt - 1, the last one past the end: O(requests), not O(windows).
            let order = time_order(times);
            let mut windows: Vec<Planned> = Vec::new();
            for (position, &request) in order.iter().enumerate() {
                let since_start = usize::try_from(times[request].checked_sub(t_start)? / dt).ok()?;
                let k = since_start.saturating_sub(1).min(count - 1);
                match windows.last_mut() {
                    Some(last) if last.t_end == tick(k).expect("checked") => last.answers.end = position + 1,
                    _ => windows.push(window(k, position..position + 1)),
                }
            }
            (times.to_vec(), order, Some(windows))
        }
    })
}

/// Renders planned windows on `threads` rayon threads (one: on the calling thread): the
/// windows in a few contiguous runs per thread, each run with a finder placed at its first
/// window.
fn render_planned(
    jobs: Vec<(Targets<'_>, &Planned)>,
    renderer: Renderer,
    threads: usize,
    grouping: &Grouping,
    events: &impl EventSource,
) -> Result<(), FramesError> {
    let render_run = |jobs: Vec<(Targets<'_>, &Planned)>, prefault: bool| {
        let Some(&(_, first)) = jobs.first() else { return };
        let (mut renderer, mut lookback) = (renderer.clone(), Vec::new());
        let mut finder = grouping.finder(events, first.t_end);
        for (targets, window) in jobs {
            window.lookback_into(&mut lookback);
            targets.render(&mut renderer, &finder.select(&lookback, window.t_end), prefault);
        }
    };
    if threads == 1 {
        render_run(jobs, false);
        return Ok(());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|error| FramesError::Threads { threads, reason: error.to_string() })?;
    // Several runs per thread, so that one thread's heavy stretch is shared out.
    let run = jobs.len().div_ceil(4 * threads).max(1);
    pool.install(|| jobs.into_par_iter().chunks(run).for_each(|jobs| render_run(jobs, true)));
    Ok(())
}

/// Runs the clock on the calling thread (`partitioner` is clock-only) and renders each window
/// from `index` on `threads - 1` workers, each with its own cursor and a short queue of
/// windows in time order; a window whose workers are all behind is rendered here.
fn render_parallel<'a>(
    partitioner: &mut Partitioner,
    events: &impl EventSource,
    mut renderer: Renderer,
    threads: usize,
    grouping: &Grouping,
    mut targets_of: impl FnMut(&Tick<'_>) -> Option<Targets<'a>>,
) -> Result<(), FramesError> {
    let workers = threads.saturating_sub(1).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .map_err(|error| FramesError::Threads { threads, reason: error.to_string() })?;
    pool.in_place_scope(|scope| {
        let queues: Vec<SyncSender<Job<'a>>> = (0..workers)
            .map(|_| {
                let (queue, jobs) = sync_channel::<Job<'a>>(QUEUED);
                let mut renderer = renderer.clone();
                scope.spawn(move |_| {
                    let mut finder = grouping.finder(events, i64::MIN);
                    for job in jobs {
                        job.render(&mut renderer, &mut finder);
                    }
                });
                queue
            })
            .collect();
        let mut here = grouping.finder(events, i64::MIN);
        let mut turn = 0;
        feed(partitioner, events, |tick| {
            let Some(targets) = targets_of(tick) else { return };
            let mut lookback = GRIDS.take(tick.lookback.len());
            lookback.extend_from_slice(tick.lookback);
            let mut job = Job { targets, t_end: tick.t_end, lookback };
            // Round robin over the workers with room in their queue.
            for k in 0..workers {
                let worker = (turn + k) % workers;
                match queues[worker].try_send(job) {
                    Ok(()) => {
                        turn = worker + 1;
                        return;
                    }
                    Err(TrySendError::Full(back) | TrySendError::Disconnected(back)) => job = back,
                }
            }
            job.render(&mut renderer, &mut here);
        });
        // Dropping the queues ends the workers' loops once they have rendered everything.
        drop(queues);
    });
    Ok(())
}

/// Frames of a live stream: push chunks of events, get the frames of the windows they
/// complete (or, with `at`, of the requested times they settle), with no per-window objects.
///
/// ```
/// use astw_core::{Config, EventsView, FrameStream, Representation};
/// let mut stream = FrameStream::new(Config::new(8, 8).unwrap(), None, Representation::Binary, None).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let frames = stream.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
/// assert_eq!(frames.t_end, vec![1_000]);
/// assert_eq!(frames.data.iter().sum::<f32>(), 1.0); // the event at t = 0, at pixel (1, 1)
/// ```
#[derive(Debug)]
pub struct FrameStream {
    partitioner: Partitioner,
    renderer: Renderer,
    /// Requested times, non-decreasing, and how many are answered.
    at: Option<Vec<i64>>,
    answered: usize,
    dt_min: i64,
}

/// What a stream call returns: frames in order, `frame_len` floats each.
impl Frames {
    fn empty(frame_len: usize) -> Self {
        Frames { t_end: Vec::new(), data: Vec::new(), frame_len, lookback: Vec::new() }
    }
}

impl FrameStream {
    pub fn new(
        config: Config,
        t0: Option<i64>,
        representation: Representation,
        at: Option<Vec<i64>>,
    ) -> Result<Self, FramesError> {
        if let Some(times) = &at {
            if let Some(position) = times.windows(2).position(|pair| pair[1] < pair[0]) {
                return Err(FramesError::Unsorted { position: position + 1, time: times[position + 1] });
            }
        }
        // A stream that could not hold even one frame is refused at once.
        let renderer = renderer_for(representation, config.width, config.height, config.patch_size)?;
        let dt_min = config.dt_min;
        let stream = FrameStream { partitioner: Partitioner::new(config, t0)?, renderer, at, answered: 0, dt_min };
        if let Some(start) = t0 {
            stream.check_first_tick(start)?;
        }
        Ok(stream)
    }

    pub fn partitioner(&self) -> &Partitioner {
        &self.partitioner
    }

    /// Floats in one frame.
    pub fn frame_len(&self) -> usize {
        self.renderer.frame_len()
    }

    /// A requested time before the first tick can never be answered.
    fn check_first_tick(&self, start: i64) -> Result<(), FramesError> {
        let first = start + self.dt_min;
        match self.at.as_deref().and_then(|times| times.first()) {
            Some(&time) if time < first => Err(FramesError::BeforeFirstTick { time, position: 0, first }),
            _ => Ok(()),
        }
    }

    /// Refuses, unchanged, a call that completes the windows up to `t` when their frames
    /// could not be allocated (without `at`: at least one per `dt_max` from the next tick on;
    /// `first`: the first event's time, if the clock has not started). After a long pause,
    /// advance in steps first.
    fn check_room_until(&self, t: i64, first: Option<i64>) -> Result<(), FramesError> {
        let windows = self.partitioner.fewest_windows_until(t, first);
        let frames = match &self.at {
            None => windows,
            // The call answers the requested times below the last emitted tick's successor,
            // at most `dt_max` past `t`: all of those are counted (a call answering fewer may
            // be refused too; the times within one `dt_max` all take one tick's frame).
            Some(times) if windows > 0 => {
                let reach = t.saturating_add(self.partitioner.config().dt_max);
                times[self.answered..].partition_point(|&time| time < reach)
            }
            Some(_) => 0,
        };
        check_room(frames, self.frame_len() * size_of::<f32>())
    }

    /// Appends a chunk; returns the frames it completes. A refused chunk changes nothing.
    pub fn push(&mut self, events: &impl EventSource) -> Result<Frames, FramesError> {
        self.partitioner.check(events)?;
        if self.partitioner.next_tick().is_none() && !events.is_empty() {
            self.check_first_tick(events.t(0))?;
        }
        if !events.is_empty() {
            self.check_room_until(events.t(events.len() - 1), Some(events.t(0)))?;
        }
        let mut out = Frames::empty(self.frame_len());
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.push_with(events, |tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }

    /// Declares that no event earlier than `t` will come; returns the frames that completes.
    pub fn advance(&mut self, t: i64) -> Result<Frames, FramesError> {
        self.check_room_until(t, None)?;
        let mut out = Frames::empty(self.frame_len());
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.advance_with(t, |tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }

    /// Ends the stream: the remaining frames (every requested time left takes the last window).
    pub fn flush(&mut self) -> Result<Frames, FramesError> {
        if let Some(times) = &self.at {
            check_room(times.len() - self.answered, self.frame_len() * size_of::<f32>())?;
        }
        let mut out = Frames::empty(self.frame_len());
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.flush_with(|tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }
}

/// Renders `tick` into `out` once for every requested time it answers (once, without `at`).
fn collect(renderer: &mut Renderer, at: Option<&[i64]>, answered: &mut usize, tick: &Tick<'_>, out: &mut Frames) {
    let repeats = match at {
        None => 1,
        Some(times) => {
            let first = *answered;
            while *answered < times.len() && (tick.last || times[*answered] < tick.t_next) {
                *answered += 1;
            }
            *answered - first
        }
    };
    if repeats == 0 {
        return;
    }
    let len = out.frame_len;
    let start = out.data.len();
    out.data.resize(start + len, 0.0);
    renderer.render(&tick.selection, &mut out.data[start..]);
    for _ in 1..repeats {
        out.data.extend_from_within(start..start + len);
    }
    out.t_end.extend(std::iter::repeat_n(tick.t_end, repeats));
    for _ in 0..repeats {
        out.lookback.extend_from_slice(tick.lookback);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EventsView;

    /// A bursty pseudo-random stream: dense clusters and quiet stretches, so windows vary.
    fn stream(n: usize) -> (Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>) {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            state >> 33
        };
        let (mut x, mut y, mut t, mut p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut now = 0i64;
        for i in 0..n {
            now += if (i / 500) % 3 == 0 { (next() % 5) as i64 } else { (next() % 400) as i64 };
            let cluster = (i / 500) % 4;
            x.push((cluster * 12 + (next() % 10) as usize) as u16);
            y.push((next() % 32) as u16);
            t.push(now);
            p.push((next() % 2) as u8);
        }
        (x, y, t, p)
    }

    #[test]
    fn every_rendering_path_gives_the_same_frames() {
        let (x, y, t, p) = stream(20_000);
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let at: Vec<i64> = (0..40).map(|i| 3_000 + (i * 7_919) % 900_000).collect();
        let adaptive = |patch_size| Config {
            patch_size,
            dt_min: 200,
            t_ref: 20_000,
            dt_max: 20_000,
            ..Config::new(48, 32).unwrap()
        };
        let fixed = Config { dt_min: 2_000, dt_max: 2_000, ..adaptive(4) };
        let global = Config { patch_size: 48, ..adaptive(4) };
        // Patches of 4 keep run-length lookbacks far below the frames' size (windows planned
        // by the counting pass, rendered from the index); single-pixel patches with varied
        // lookbacks do not (the clock runs again while workers render). Fixed windows and a
        // single patch need no index: each window's range of the stream, grouped on the spot.
        let stack = Representation::StackedHistogram { bins: 3, cutoff: 2 };
        for (config, representation, path) in [
            (adaptive(4), Representation::Count, ["one thread", "index"]),
            (adaptive(1), Representation::Binary, ["one thread", "clock again"]),
            (adaptive(2), Representation::Voxel { bins: 3 }, ["one thread", "index"]),
            (fixed.clone(), Representation::TimeSurface, ["ranges"; 2]),
            (fixed, Representation::Voxel { bins: 4 }, ["ranges"; 2]),
            (global.clone(), stack, ["ranges"; 2]),
            (global, Representation::Count, ["ranges"; 2]),
        ] {
            // The reference: every window rendered at its tick from the streaming buckets.
            let mut stream = FrameStream::new(config.clone(), None, representation, None).unwrap();
            let (mut all, rest) = (stream.push(&events).unwrap(), stream.flush().unwrap());
            all.t_end.extend(rest.t_end);
            all.data.extend(rest.data);
            assert!(all.data.iter().any(|&value| value != 0.0));
            for times in [None, Some(&at[..])] {
                // With `at`, each time takes the latest window ending at or before it.
                let taken: Vec<usize> = match times {
                    None => (0..all.t_end.len()).collect(),
                    Some(times) => {
                        times.iter().map(|&time| all.t_end.partition_point(|&end| end <= time) - 1).collect()
                    }
                };
                let expected_t_end: Vec<i64> = taken.iter().map(|&k| all.t_end[k]).collect();
                let expected: Vec<f32> =
                    taken.iter().flat_map(|&k| all.data[k * all.frame_len..][..all.frame_len].to_vec()).collect();
                for threads in [1, 2, 3] {
                    let plan = FramePlan::new(&config, None, &events, representation, times, threads).unwrap();
                    let taken = match (&plan.grouping, plan.windows.is_some()) {
                        (Some(Grouping::Index(_)), true) => "index",
                        (Some(Grouping::Index(_)), false) => "clock again",
                        (Some(Grouping::Ranges(_)), _) => "ranges",
                        (None, _) => "one thread",
                    };
                    let case = format!("{representation:?}, patch size {}, {threads} threads", config.patch_size);
                    assert_eq!(taken, path[usize::from(threads > 1)], "{case}");
                    let mut out = vec![0.0f32; plan.len() * plan.frame_len()];
                    assert_eq!(plan.render_into_zeroed(&events, &mut out).unwrap(), expected_t_end, "{case}");
                    assert!(out == expected, "{case}, at: {}", times.is_some());
                }
            }
        }
    }

    #[test]
    fn fixed_windows_in_closed_form_equal_the_clocks() {
        let (x, y, mut t, p) = stream(6_000);
        // The last event exactly on a tick of the 1 ms windows (which start at the first event).
        t[5_999] = t[0] + 1_000 * ((t[5_998] - t[0]) / 1_000 + 1);
        for (dt, t0, events) in
            [(1_000, None, 6_000), (2_000, Some(-7), 6_000), (777, None, 1), (50_000, Some(0), 3_000), (3, None, 40)]
        {
            let view = EventsView::from_slices(&x[..events], &y[..events], &t[..events], &p[..events]);
            let config = Config { dt_min: dt, dt_max: dt, t_ref: 20_000, ..Config::new(48, 32).unwrap() };
            let (first, last) = (t0.unwrap_or(t[0]) + dt, t[events - 1]);
            // Unsorted, repeated, on and between ticks, and past the end.
            let at = [last, first, first + 3 * dt, first + dt - 1, last + 5 * dt, first];
            for times in [None, Some(&at[..])] {
                let clock = Partitioner::clock_only(config.clone(), t0).unwrap();
                let expected = planned_windows(clock, &view, times, 1 << 30);
                assert!(expected.2.as_ref().is_some_and(|windows| !windows.is_empty()));
                assert_eq!(fixed_windows(&config, t0, &view, times), Some(expected), "dt {dt}, {events} events");
            }
        }
        let adaptive = Config { dt_min: 200, dt_max: 2_000, ..Config::new(48, 32).unwrap() };
        let view = EventsView::from_slices(&x, &y, &t, &p);
        assert_eq!(fixed_windows(&adaptive, None, &view, None), None, "not fixed: the clock decides");
        let late = [1i64 << 62];
        let near_the_end = EventsView::from_slices(&x[..1], &y[..1], &late, &p[..1]);
        let long = Config { dt_min: i64::MAX / 2, dt_max: i64::MAX / 2, ..adaptive };
        assert_eq!(fixed_windows(&long, None, &near_the_end, None), None, "a tick past i64");
    }

    #[test]
    fn frames_too_large_to_allocate_are_refused_before_the_clock_runs() {
        let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 1 << 50], [1u8, 0]);
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let frame_bytes = 2 * 640 * 480 * 4;
        for config in
            [Config { dt_min: 1_000, dt_max: 1_000, ..Config::new(640, 480).unwrap() }, Config::new(640, 480).unwrap()]
        {
            let frames_at_least = (1usize << 50) / config.dt_max as usize + 1;
            for threads in [1, 2] {
                let refused = frames(&config, None, &events, Representation::Count, None, threads);
                assert_eq!(refused, Err(FramesError::TooLarge { frames: frames_at_least, frame_bytes }));
            }
        }
        // A stream refuses, unchanged, a push or a watermark past a pause whose frames would
        // not fit, and goes on from where it was.
        let config = Config::new(640, 480).unwrap();
        let mut stream = FrameStream::new(config.clone(), None, Representation::Count, None).unwrap();
        let one = |i: usize| EventsView::from_slices(&x[i..i + 1], &y[i..i + 1], &t[i..i + 1], &p[i..i + 1]);
        assert!(stream.push(&one(0)).unwrap().t_end.is_empty());
        let frames_at_least = ((1usize << 50) - config.dt_min as usize) / config.dt_max as usize + 1;
        assert_eq!(stream.push(&one(1)), Err(FramesError::TooLarge { frames: frames_at_least, frame_bytes }));
        assert!(matches!(stream.advance(1 << 50), Err(FramesError::TooLarge { .. })));
        assert_eq!(stream.partitioner().pushed(), 1);
        let later = stream.push(&EventsView::from_slices(&[3], &[4], &[3 * config.dt_min], &[1])).unwrap();
        assert_eq!(later.t_end, vec![config.dt_min], "the first window, T_0 = t_start + dt_min");
        assert!(check_room(usize::MAX / 2, 3).is_err(), "the product overflows");
        assert!(check_room(1 << 18, 4096).is_ok(), "1 GiB of address space");
    }

    /// A frame (or a voxel scratch) too large for memory is refused where it would be made:
    /// a stream at construction, a window's `to_frame`, and a stream with `at` before a call
    /// answering more requested times than their frames could take.
    #[test]
    fn one_frame_too_large_to_allocate_is_refused() {
        let huge = Config { width: 65_535, height: 65_535, patch_size: 256, ..Config::new(64, 48).unwrap() };
        let stacked = Representation::StackedHistogram { bins: 10, cutoff: 10 };
        let frame_bytes = 20 * 65_535 * 65_535 * 4;
        let refused = FrameStream::new(huge.clone(), None, stacked, None).map(|_| ());
        assert_eq!(refused, Err(FramesError::TooLarge { frames: 1, frame_bytes }));
        // One patch over the whole sensor: the voxel scratch is a frame of float64 per bin.
        let global = Config { patch_size: 65_535, kernel: 1, ..huge.clone() };
        let scratch = 1024 * 65_535 * 65_535 * 8;
        let refused = FrameStream::new(global, None, Representation::Voxel { bins: 1024 }, None).map(|_| ());
        assert_eq!(refused, Err(FramesError::TooLarge { frames: 1, frame_bytes: scratch }));
        let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
        let mut partitioner = Partitioner::new(huge, None).unwrap();
        let windows = partitioner.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
        assert_eq!(windows[0].to_frame(stacked), Err(FramesError::TooLarge { frames: 1, frame_bytes }));
        // 2^24 requested times, one per ms: 400 GB of frames, all below the second event.
        let config = Config::new(64, 48).unwrap();
        let at: Vec<i64> = (0..1 << 24).map(|i| 1_000 + 1_000 * i).collect();
        let mut stream = FrameStream::new(config.clone(), None, Representation::Count, Some(at)).unwrap();
        let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 1 << 35], [1u8, 0]);
        assert!(stream.push(&EventsView::from_slices(&x[..1], &y[..1], &t[..1], &p[..1])).unwrap().t_end.is_empty());
        let frame_bytes = 2 * 64 * 48 * 4;
        let refused = stream.push(&EventsView::from_slices(&x[1..], &y[1..], &t[1..], &p[1..]));
        assert_eq!(refused, Err(FramesError::TooLarge { frames: 1 << 24, frame_bytes }));
        assert_eq!(stream.flush(), Err(FramesError::TooLarge { frames: 1 << 24, frame_bytes }));
        assert_eq!(stream.partitioner().pushed(), 1, "refused unchanged");
        // Through the pause in steps: each answers the times its ticks reach, a few at a time.
        let few = stream.advance(101_000).unwrap();
        let most = (101_000 + config.dt_max - 1_000) as usize / 1_000;
        assert!((100..=most).contains(&few.t_end.len()), "{} frames", few.t_end.len());
        assert_eq!(few.data.len(), few.t_end.len() * 2 * 64 * 48);
    }

    #[test]
    fn the_grouping_is_held_only_when_small_beside_the_frames() {
        let (x, y, t, p) = stream(20_000);
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let config = Config { dt_min: 200, t_ref: 20_000, dt_max: 20_000, ..Config::new(48, 32).unwrap() };
        let span_windows = (t[t.len() - 1] - t[0]) as usize / 20_000 + 1;
        let grouped = 20_000 * std::mem::size_of::<Event>();
        assert!(grouping_fits(&config, None, &events, None, 1, grouped));
        assert!(!grouping_fits(&config, None, &events, None, grouped / span_windows - 1, 0));
        assert!(grouping_fits(&config, None, &events, None, grouped / span_windows + 1, 0));
        assert!(!grouping_fits(&config, None, &events, Some(&[5_000; 3]), grouped / 3 - 1, 0));
        assert!(grouping_fits(&config, None, &events, Some(&[5_000; 3]), grouped / 3, 0));
    }

    #[test]
    fn clock_only_ticks_equal_the_full_partitioners() {
        let (x, y, t, p) = stream(20_000);
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let config = Config { dt_min: 200, t_ref: 20_000, dt_max: 20_000, ..Config::new(48, 32).unwrap() };
        let mut full = Partitioner::new(config.clone(), None).unwrap();
        let mut expected = Vec::new();
        feed(&mut full, &events, |tick| expected.push(tick.t_end));
        assert!(expected.len() > 50);
        assert_eq!(ticks(&config, None, &events).unwrap(), expected);
    }
}
