//! Planning a recording's frames: which windows, how many, and how the rendering threads find
//! their events (the clock's pass, the closed form of fixed windows, the grouping by patch).

use super::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// A checked [`frames`] request whose output size is known before anything is rendered, so
/// the caller can allocate the output where it wants it (the Python binding: in NumPy, whose
/// allocator asks the kernel for huge pages, so the output takes far fewer page faults).
///
/// ```
/// use astw_core::{Config, EventsView, FrameDtype, FramePlan, Representation};
/// let config = Config::new(8, 8).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let events = EventsView::from_slices(&x, &y, &t, &p);
/// let plan = FramePlan::new(&config, None, &events, Representation::Binary, FrameDtype::Float32, Some(&[1_500]), 1).unwrap();
/// let mut out = vec![0.0f32; plan.len() * plan.frame_len()];
/// assert_eq!(plan.render_into_zeroed(&events, &mut out).unwrap(), vec![1_000]);
/// assert_eq!(out.iter().sum::<f32>(), 1.0);
/// ```
#[derive(Debug)]
pub struct FramePlan {
    pub(super) config: Config,
    t0: Option<i64>,
    pub(super) renderer: Renderer,
    /// The requested times (every tick's `t_end` without `at`), and their positions in time order.
    pub(super) times: Vec<i64>,
    pub(super) order: Vec<usize>,
    /// Rendering threads, and (more than one) how they find a window's events.
    pub(super) threads: usize,
    pub(super) grouping: Option<Grouping>,
    /// With a grouping, and lookback grids small beside the frames (at most a quarter of
    /// their bytes, as run-length codes): the windows to render, kept by the counting pass,
    /// so that rendering needs no second run of the clock and every thread renders.
    pub(super) windows: Option<Vec<Planned>>,
}

/// How the rendering threads find a window's events.
#[derive(Debug)]
pub(super) enum Grouping {
    /// In the recording grouped by patch once (24 bytes per event).
    Index(PatchIndex),
    /// Every window's patches share one lookback (fixed windows, or one patch): in the
    /// window's own range of the stream, grouped by patch by the thread rendering it.
    Ranges(Grid),
}

impl Grouping {
    /// A rendering thread's finder, for windows ending at `t_end` or later.
    pub(super) fn finder<'a, S: EventSource>(&'a self, events: &'a S, t_end: i64) -> Finder<'a, S> {
        match self {
            Grouping::Index(index) => Finder::Index(Cursor::at(index, t_end), index),
            Grouping::Ranges(grid) => Finder::Ranges(RangeGroups::new(events, grid)),
        }
    }
}

/// One rendering thread's way to the events of its windows, taken in time order.
pub(super) enum Finder<'a, S> {
    Index(Cursor, &'a PatchIndex),
    Ranges(RangeGroups<'a, S>),
}

impl<S: EventSource> Finder<'_, S> {
    pub(super) fn select<'b>(&'b mut self, lookback: &'b [i64], t_end: i64) -> Selection<'b> {
        match self {
            Finder::Index(cursor, index) => cursor.select(index, lookback, t_end),
            Finder::Ranges(ranges) => ranges.select(lookback, t_end),
        }
    }

    /// Renders the window ending at `t_end` into `targets`: straight from the stream where
    /// its patches share one lookback and the representation allows (no grouping by patch),
    /// else from its selection.
    pub(super) fn render<C: Cell>(
        &mut self,
        renderer: &mut Renderer,
        targets: Targets<'_, C>,
        (lookback, t_end): (&[i64], i64),
        prefault: bool,
    ) {
        match self {
            Finder::Ranges(ranges) if renderer.renders_in_stream_order() => {
                let range = ranges.range(lookback, t_end);
                let (events, window) = (ranges.events(), (t_end - lookback[0], lookback[0]));
                targets.render_with(
                    || range.len(),
                    prefault,
                    |out| renderer.render_stream(events, range.clone(), window, out),
                );
            }
            _ => targets.render(renderer, &self.select(lookback, t_end), prefault),
        }
    }
}

/// A window some requested times take: its end, its lookback grid as runs of equal values
/// (`(count, lookback)`: most patches of a window share a few values, the clamps, or the one
/// window of fixed windows), and which of the plan's time-ordered requests it answers
/// (`order[answers]`).
#[derive(Debug, PartialEq)]
pub(super) struct Planned {
    pub(super) t_end: i64,
    pub(super) lookback: Vec<(u32, i64)>,
    pub(super) answers: std::ops::Range<usize>,
}

impl Planned {
    pub(super) fn new(t_end: i64, grid: impl IntoIterator<Item = i64>, answers: std::ops::Range<usize>) -> Self {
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
    pub(super) fn uniform(t_end: i64, patches: usize, lookback: i64, answers: std::ops::Range<usize>) -> Self {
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
    pub(super) fn is_uniform(&self) -> bool {
        self.lookback.windows(2).all(|pair| pair[0].1 == pair[1].1)
    }

    /// The lookback grid, into `grid`.
    pub(super) fn lookback_into(&self, grid: &mut Vec<i64>) {
        grid.clear();
        for &(count, value) in &self.lookback {
            grid.extend(std::iter::repeat_n(value, count as usize));
        }
    }

    /// Bytes the plan holds for this window.
    pub(super) fn bytes(&self) -> usize {
        self.lookback.len() * std::mem::size_of::<(u32, i64)>()
    }
}

/// The requests (positions into `order`, from `*next` on) that a window answers: those with
/// `t_end <= time < t_next` (its tick's next), or all that are left for the `last` window.
pub(super) fn answered(
    last: bool,
    t_next: i64,
    times: &[i64],
    order: &[usize],
    next: &mut usize,
) -> std::ops::Range<usize> {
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
    /// they and a single patch need no grouping (see [`frames`]). The frames are refused if
    /// they could not be allocated in `dtype`.
    pub fn new(
        config: &Config,
        t0: Option<i64>,
        events: &impl EventSource,
        representation: Representation,
        dtype: FrameDtype,
        at: Option<&[i64]>,
        threads: usize,
    ) -> Result<Self, FramesError> {
        let plan = Self::new_preparing(config, t0, events, representation, dtype, at, threads, |_, _, _| ());
        plan.map(|(plan, ())| plan)
    }

    /// [`FramePlan::new`], calling `prepare(frames, frame_len, grouping)` on the calling
    /// thread once the frames are counted, while the second thread may still be grouping
    /// the events (`grouping()` says whether it still is): the time to allocate the output
    /// and fault it in with [`prefault_while`], otherwise spent waiting. Its result comes
    /// back beside the plan.
    ///
    /// ```
    /// use astw_core::{prefault_while, Config, EventsView, FrameDtype, FramePlan, Representation};
    /// let config = Config::new(8, 8).unwrap();
    /// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
    /// let events = EventsView::from_slices(&x, &y, &t, &p);
    /// let count = (Representation::Count, FrameDtype::Float32);
    /// let (plan, mut out) = FramePlan::new_preparing(&config, None, &events, count.0, count.1, None, 2, |frames, frame_len, grouping| {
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
        dtype: FrameDtype,
        at: Option<&[i64]>,
        threads: usize,
        prepare: impl FnOnce(usize, usize, &(dyn Fn() -> bool + Sync)) -> R,
    ) -> Result<(Self, R), FramesError> {
        let mut partitioner = Partitioner::clock_only(config.clone(), t0)?;
        partitioner.check(events)?;
        if let Some(times) = at {
            check_first_time(config, t0, events, times)?;
            // Past the latest requested time no window answers any.
            if let Some(&latest) = times.iter().max() {
                partitioner.stop_after(latest);
            }
        }
        let threads = threads_for(threads)?;
        // The frames' room is checked before the grids are made: they are the larger part.
        let renderer = renderer_for(representation, (config.width, config.height, config.patch_size), None)?;
        let frame_bytes = renderer.frame_len() * dtype.size();
        check_room(fewest_frames(config, t0, events, at), frame_bytes)?;
        let grid = Grid::new(config);
        // Windows whose patches all share one lookback need no grouping of the whole recording.
        let uniform = config.dt_min == config.dt_max || grid.patches() == 1;
        let indexed = threads > 1
            && !uniform
            && grouping_fits(config, t0, events, at, (frame_bytes, threads), GROUPING_ALLOWANCE);
        let stop = AtomicBool::new(false);
        let (times, order, grouping, windows, prepared) = std::thread::scope(|scope| {
            // The index is built beside the counting pass (or after it, if no thread starts).
            // Given up when the caller is asked to stop (`stop`, set by the waits below).
            let (built, finished) = std::sync::mpsc::channel();
            let (grid_ref, stop) = (&grid, &stop);
            let group = move || {
                let index = PatchIndex::unless_stopped(events, grid_ref, Some(stop));
                let _ = built.send(());
                index
            };
            let building = indexed.then(|| std::thread::Builder::new().spawn_scoped(scope, group));
            let counted = if let Some(fixed) = fixed_windows(config, t0, events, at) {
                Ok(fixed)
            } else if indexed || uniform {
                planned_windows(partitioner, events, at, frame_bytes / 4)
            } else {
                let times = match at {
                    Some(times) => Ok(times.to_vec()),
                    // Every window: one clock-only pass first, so the output is allocated once, exactly.
                    None => checked_ticks(partitioner, events),
                };
                times.map(|times| {
                    let order = time_order(&times);
                    (times, order, None)
                })
            };
            let (times, order, windows) = counted.inspect_err(|_| stop.store(true, Ordering::Relaxed))?;
            let running = building.as_ref().and_then(|started| started.as_ref().ok());
            let prepared =
                prepare(times.len(), renderer.frame_len(), &|| running.is_some_and(|handle| !handle.is_finished()));
            let grouping = match building {
                Some(Ok(building)) => {
                    let asked = crate::interrupt::wait(&finished, stop);
                    match building.join().expect("grouping checked events does not panic") {
                        Some(index) if !asked => Some(Grouping::Index(index)),
                        _ => return Err(InputError::Interrupted),
                    }
                }
                Some(Err(_)) => Some(Grouping::Index(PatchIndex::new(events, &grid))),
                // The config says every lookback is uniform; the ranges rest on it, so each
                // planned window is checked (if one were not, one thread renders).
                None if windows.as_ref().is_some_and(|kept| kept.iter().all(Planned::is_uniform)) => {
                    Some(Grouping::Ranges(Grid::new(config)))
                }
                None => None,
            };
            Ok::<_, InputError>((times, order, grouping, windows, prepared))
        })?;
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
    pub fn render_into_zeroed<C: Cell>(
        &self,
        events: &impl EventSource,
        out: &mut [C],
    ) -> Result<Vec<i64>, FramesError> {
        self.render(events, out, false)
    }

    /// [`FramePlan::render_into_zeroed`] into `out` holding anything (memory the caller owns
    /// and reuses). On several threads each frame is cleared by the thread rendering it, just
    /// before; on one, all of `out` at once, which a large memset does with stores that bypass
    /// the cache, where clearing frame by frame evicts the events about to be rendered.
    pub fn render_into<C: Cell>(&self, events: &impl EventSource, out: &mut [C]) -> Result<Vec<i64>, FramesError> {
        if self.threads == 1 {
            out.fill(C::default());
        }
        self.render(events, out, self.threads > 1)
    }

    fn render<C: Cell>(&self, events: &impl EventSource, out: &mut [C], clear: bool) -> Result<Vec<i64>, FramesError> {
        assert_eq!(out.len(), self.len() * self.frame_len(), "out holds len() frames of frame_len() cells");
        let mut t_end = vec![0i64; self.len()];
        let mut slots: Vec<Option<&mut [C]>> = out.chunks_mut(self.frame_len()).map(Some).collect();
        let order = &self.order;
        // The slots of the requests `order[answers]`: a window's frame, then its repeats.
        let mut targets = |answers: std::ops::Range<usize>, end: i64| -> Option<Targets<'_, C>> {
            let mut slots = order[answers].iter().map(|&position| {
                t_end[position] = end;
                slots[position].take().expect("each slot once")
            });
            let first = slots.next()?;
            Some(Targets { first, copies: slots.collect(), clear })
        };
        // Requests before the first tick, their frames left empty (see `before_first_tick`).
        let empty = |targets: Option<Targets<'_, C>>| {
            for frame in targets.into_iter().flat_map(|targets| std::iter::once(targets.first).chain(targets.copies)) {
                if clear {
                    frame.fill(C::default());
                }
            }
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
                    let early = before_first_tick(tick, &mut next, order.len(), |i| self.times[order[i]]);
                    empty(targets(early, tick.t_prev));
                    targets(answered(tick.last, tick.t_next, &self.times, order, &mut next), tick.t_end)
                };
                let mut partitioner = match grouping {
                    Some(_) => Partitioner::clock_only(self.config.clone(), self.t0)?,
                    None => Partitioner::new(self.config.clone(), self.t0)?,
                };
                partitioner.check(events)?;
                if let Some(&latest) = self.times.iter().max() {
                    partitioner.stop_after(latest);
                }
                match grouping {
                    Some(grouping) => render_parallel(
                        &mut partitioner,
                        events,
                        self.renderer.clone(),
                        self.threads,
                        grouping,
                        targets_of,
                    )?,
                    None => render_here(&mut partitioner, events, self.renderer.clone(), targets_of)?,
                }
            }
        }
        Ok(t_end)
    }
}

/// Bytes the grouped recording may take whatever the frames' size.
pub(super) const GROUPING_ALLOWANCE: usize = 1 << 30;

/// Whether the recording grouped by patch (24 bytes per event) is worth holding: within
/// `allowance` bytes, or no larger than the frames themselves (at least one window per
/// `dt_max` of the stream without `at`), and able to be allocated now beside the frames and
/// what rendering from it on `threads` threads adds per patch (the groups' bounds, and each
/// thread's cursor: on a fine grid they outweigh a short recording). Else the recording
/// renders on one thread, in memory bounded like a stream's.
pub(super) fn grouping_fits(
    config: &Config,
    t0: Option<i64>,
    events: &impl EventSource,
    at: Option<&[i64]>,
    (frame_bytes, threads): (usize, usize),
    allowance: usize,
) -> bool {
    let grouped = events.len().saturating_mul(std::mem::size_of::<Event>());
    let frames = fewest_frames(config, t0, events, at).saturating_mul(frame_bytes);
    let (rows, cols) = config.grid_shape();
    let per_patch = PatchIndex::BYTES_PER_PATCH + threads.saturating_mul(Cursor::BYTES_PER_PATCH);
    let rendering = (rows * cols).saturating_mul(per_patch);
    let worth = grouped <= allowance || grouped <= frames;
    worth && crate::recycle::can_allocate(1, grouped.saturating_add(frames).saturating_add(rendering))
}

/// The fewest frames a request makes: one per requested time, else at least one window per
/// `dt_max` of the stream (no step is longer).
pub(super) fn fewest_frames(config: &Config, t0: Option<i64>, events: &impl EventSource, at: Option<&[i64]>) -> usize {
    match at {
        Some(times) => times.len(),
        None if events.is_empty() => 0,
        None => {
            let span = events.t(events.len() - 1).saturating_sub(t0.unwrap_or(events.t(0)));
            usize::try_from(span / config.dt_max).unwrap_or(0).saturating_add(1)
        }
    }
}

/// A requested time before the first tick can never be answered (nor any time, without events
/// or `t0`); the error names the earliest such time.
pub(super) fn check_first_time(
    config: &Config,
    t0: Option<i64>,
    events: &impl EventSource,
    times: &[i64],
) -> Result<(), FramesError> {
    let Some((position, &time)) = times.iter().enumerate().min_by_key(|&(_, &time)| time) else { return Ok(()) };
    // Without events no window ends, whatever t0: the clock stops at the first tick past the
    // last event, and there is none.
    match (!events.is_empty()).then(|| t0.unwrap_or(events.t(0))) {
        None => Err(FramesError::NoWindows { time, position }),
        Some(start) if time < start + config.dt_min => {
            Err(FramesError::BeforeFirstTick { time, position, first: start + config.dt_min })
        }
        _ => Ok(()),
    }
}

/// Requests' positions sorted by time (stable: equal times keep their order).
pub(super) fn time_order(times: &[i64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..times.len()).collect();
    order.sort_by_key(|&position| times[position]);
    order
}

/// A counting pass's result: the requested times (every window's `t_end` without `at`),
/// their time order, and the windows to render if kept.
pub(super) type Plan = (Vec<i64>, Vec<usize>, Option<Vec<Planned>>);

/// Runs the clock over checked `events` once, keeping each window some request takes (every
/// window without `at`) while their lookback grids stay within `budget` bytes per frame on
/// average; returns the requested times, their time order and those windows (None past the
/// budget: rendering then runs the clock again).
pub(super) fn planned_windows(
    mut partitioner: Partitioner,
    events: &impl EventSource,
    at: Option<&[i64]>,
    budget: usize,
) -> Result<Plan, InputError> {
    let mut windows = Some(Vec::new());
    let (mut kept, mut allowed) = (0, 0);
    let mut keep = |answers: std::ops::Range<usize>, window: &dyn Fn(std::ops::Range<usize>) -> Planned| {
        let Some(planned) = windows.as_mut().filter(|_| !answers.is_empty()) else { return };
        allowed += budget * answers.len();
        let window = window(answers);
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
                // Times before the first tick: an empty window (lookbacks 0) at t_start.
                let early = before_first_tick(tick, &mut next, order.len(), |i| times[order[i]]);
                keep(early, &|answers| Planned::uniform(tick.t_prev, tick.lookback.len(), 0, answers));
                let answers = answered(tick.last, tick.t_next, times, &order, &mut next);
                keep(answers, &|answers| Planned::new(tick.t_end, tick.lookback.iter().copied(), answers));
            })?;
            Ok((times.to_vec(), order, windows))
        }
        None => {
            let mut times = Vec::new();
            feed(&mut partitioner, events, |tick| {
                let answers = times.len()..times.len() + 1;
                keep(answers, &|answers| Planned::new(tick.t_end, tick.lookback.iter().copied(), answers));
                times.push(tick.t_end);
            })?;
            let order = (0..times.len()).collect();
            Ok((times, order, windows))
        }
    }
}

/// The windows [`planned_windows`] would keep for fixed windows (`dt_min == dt_max`), in
/// closed form, without running the clock: then `G = dt_max` whatever the density and every
/// step is `dt`, so `T_k = t_start + (k + 1) dt`, every lookback is `dt`, and the last window
/// is the first with `T_k` past the last event. None for any other config, for no events, or
/// where a time would leave i64 (the clock then decides).
pub(super) fn fixed_windows(
    config: &Config,
    t0: Option<i64>,
    events: &impl EventSource,
    at: Option<&[i64]>,
) -> Option<Plan> {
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
