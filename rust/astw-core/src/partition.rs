//! The streaming partitioner: buffers, the tick loop, and what may be forgotten.

use crate::clock::Clock;
use crate::density::Density;
use crate::events::{check_chunk, EventRange, Floor, InputError, TIME_LIMIT};
use crate::occupancy::Occupancy;
use crate::recycle::can_allocate;
use crate::retrieval::lease::HOLD_EVENTS;
use crate::retrieval::log::EventLog;
use crate::retrieval::select::Selection;
use crate::window::{Sensor, Tick, Window};
use crate::{threads_for, Config, ConfigError, Controller, EventSource, Grid};

mod dry;
mod room;

/// ASTW over a stream pushed in chunks of any size. Every tick is emitted once all events
/// before it are known, and the windows are the same however the stream is split.
///
/// ```
/// use astw_core::{Config, EventsView, Partitioner};
/// let mut partitioner = Partitioner::new(Config::new(8, 8).unwrap(), None).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let windows = partitioner.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
/// // T_0 = t_start + dt_min = 1000 is known complete once t = 5000 has arrived.
/// assert_eq!(windows.iter().map(|w| w.t_end).collect::<Vec<_>>(), vec![1000]);
/// // One event in R = 1000 over the 64 px the 3 x 3 kernel covers: D = 1 / 64000, so the
/// // next tick comes a window of γ / D = 108800 later.
/// let last = partitioner.flush().unwrap();
/// assert_eq!(last[0].t_end, 1000 + 108_800);
/// assert_eq!(last[0].with_selection(|selection| selection.indices()), vec![0, 1]);
/// ```
#[derive(Debug)]
pub struct Partitioner {
    config: Config,
    grid: Grid,
    density: Density,
    log: EventLog,
    clock: Option<Clock>,
    t0: Option<i64>,
    last_t: Option<i64>,
    watermark: Option<i64>,
    /// Events with `t < T_k` already counted (and made selectable): a global index.
    entered: u64,
    /// Events with `t < T_k - R` already subtracted again.
    left: u64,
    lookback: Vec<i64>,
    /// The closed-loop controller's state (`controller = "occupancy"`).
    occupancy: Option<Occupancy>,
    /// The clock has started but its first tick is not known yet (the occupancy start rule,
    /// or the count of `controller = "events"`): `clock.next` holds the latest it can be,
    /// `t_start + dt_max`.
    starting: bool,
    finished: bool,
    /// A call was stopped part-way ([`crate::interrupt`]): the windows it had completed were
    /// never handed out, so the stream cannot go on.
    interrupted: bool,
    /// Windows whose events lie among the last this many are not copied out of the buffer
    /// ([`HOLD_EVENTS`]; the tests lower it to see copies on short scenes).
    pub(crate) hold: u64,
    /// The buffer's size (estimated, [`EventLog::bytes_per_event`]) up to which room was last
    /// found (see [`Partitioner::check_growth`]).
    room_until: usize,
    /// No tick after this time is wanted ([`Partitioner::stop_after`]), and the events taken
    /// once the clock passed it, counted but not kept.
    horizon: Option<i64>,
    passed: u64,
}

/// The partitioner's dense state per patch, allocated when it is made or at its first ticks
/// (a grid this fine for the process's room is refused, not left to abort on an allocation):
/// the clock's (the neighbourhood areas, density counts and smoothed density, the lookback
/// grid, a tick's grids), the buckets' (a bucket, its entered, newest, middle and dropped
/// counts, its window start, the times there and before, the band cut's count) and per
/// thread the tally's 16-byte slot, where the log has buckets.
const CLOCK_BYTES: usize = 64;
const BUCKET_BYTES: usize = 96;
const TALLY_BYTES: usize = 16;

/// Events [`Partitioner::accept`] takes in at a time.
const PIECE_EVENTS: usize = 1 << 20;

/// How far the tick loop may run.
#[derive(Clone, Copy)]
enum Until {
    /// Every event before this time is known: emit the ticks `T_k <= time`.
    Known(i64),
    /// End of stream: emit until a tick passes the last event.
    End,
}

impl Partitioner {
    /// A partitioner for `config`; with `t0` the clock starts there (else at the first event).
    pub fn new(config: Config, t0: Option<i64>) -> Result<Self, ConfigError> {
        Self::with_retrieval(config, t0, true, 1)
    }

    /// [`Partitioner::new`] working its buckets on `threads` threads (0: one per core; bands
    /// of patches, see docs/design.md): the same windows, indices and frames on any number.
    /// More than [`crate::MOST_THREADS`] is refused (see [`threads_for`]).
    ///
    /// ```
    /// use astw_core::{Config, EventsView, Partitioner};
    /// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
    /// let events = EventsView::from_slices(&x, &y, &t, &p);
    /// let mut one = Partitioner::new(Config::new(8, 8).unwrap(), None).unwrap();
    /// let mut two = Partitioner::with_threads(Config::new(8, 8).unwrap(), None, 2).unwrap();
    /// let ends = |windows: Vec<astw_core::Window>| windows.iter().map(|w| w.t_end).collect::<Vec<_>>();
    /// assert_eq!(ends(one.push(&events).unwrap()), ends(two.push(&events).unwrap()));
    /// ```
    pub fn with_threads(config: Config, t0: Option<i64>, threads: usize) -> Result<Self, ConfigError> {
        Self::with_retrieval(config, t0, true, threads_for(threads)?)
    }

    /// A partitioner that runs the clock only (counting the windows of a recording): it
    /// keeps no buckets, so its ticks' times and grids are read, never their selections.
    pub(crate) fn clock_only(config: Config, t0: Option<i64>) -> Result<Self, ConfigError> {
        Self::with_retrieval(config, t0, false, 1)
    }

    fn with_retrieval(config: Config, t0: Option<i64>, retrieval: bool, threads: usize) -> Result<Self, ConfigError> {
        config.validate()?;
        if let Some(t0) = t0 {
            if !(-TIME_LIMIT..=TIME_LIMIT).contains(&t0) {
                return Err(ConfigError {
                    name: "t0",
                    rule: "must lie in -2^62 ..= 2^62".into(),
                    value: t0.to_string(),
                });
            }
        }
        let (rows, cols) = config.grid_shape();
        let patches = rows * cols;
        let occupancy = match config.controller {
            Controller::Paper | Controller::Events(_) => None,
            Controller::Occupancy => Some(Occupancy::new(&config).map_err(|rule| ConfigError {
                name: "controller",
                rule,
                value: "\"occupancy\"".into(),
            })?),
        };
        let per_patch = CLOCK_BYTES + if retrieval { BUCKET_BYTES + TALLY_BYTES * threads } else { 0 };
        if !can_allocate(patches, per_patch) {
            return Err(ConfigError {
                name: "patch_size",
                rule: format!(
                    "must leave room for the partitioner's state: {patches} patches of {per_patch} bytes each \
                     ({:.1} GB) are more than this process can allocate now; use a larger patch_size",
                    (patches * per_patch) as f64 / 1e9
                ),
                value: config.patch_size.to_string(),
            });
        }
        let grid = Grid::new(&config);
        let starting = config.controller != Controller::Paper;
        let log = EventLog::with_threads(patches, retrieval, threads).map_err(|reason| ConfigError {
            name: "threads",
            rule: format!("must be a number of threads this machine can start ({reason})"),
            value: threads.to_string(),
        })?;
        Ok(Partitioner {
            clock: t0.map(|t0| Self::start_clock(&config, t0)),
            occupancy,
            starting,
            density: Density::new(patches),
            log,
            lookback: vec![0; patches],
            config,
            grid,
            t0,
            last_t: None,
            watermark: None,
            entered: 0,
            left: 0,
            finished: false,
            interrupted: false,
            hold: HOLD_EVENTS,
            room_until: 0,
            horizon: None,
            passed: 0,
        })
    }

    /// The clock from `t_start`: `T_0 = t_start + dt_min`, or, while the occupancy start rule
    /// waits, `t_start + dt_max` at the latest.
    fn start_clock(config: &Config, start: i64) -> Clock {
        match config.controller {
            Controller::Paper => Clock::new(start, config.dt_min),
            Controller::Occupancy | Controller::Events(_) => Clock::new(start, config.dt_max),
        }
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The threads the buckets are worked on.
    pub fn threads(&self) -> usize {
        self.log.threads()
    }

    /// `(gy, gx)`
    pub fn grid_shape(&self) -> (usize, usize) {
        (self.grid.rows, self.grid.cols)
    }

    /// Events held in the buffer now: those the clock may still need (the last
    /// `max(t_ref, dt_max)` plus one step, and the events pushed ahead of the clock) and those
    /// live windows still read (at most `dt_max` more), at most twice over: a patch's bucket
    /// is trimmed once half of it is dead.
    pub fn buffered(&self) -> u64 {
        self.log.held()
    }

    /// The timestamp of the last event accepted, if any.
    pub fn last_event(&self) -> Option<i64> {
        self.last_t
    }

    /// Events accepted so far.
    pub fn pushed(&self) -> u64 {
        self.log.total() + self.passed
    }

    /// Wants no tick after `t` (a sampled stream's last requested time): the clock stops once
    /// its next tick is past `t`, and events taken after that are checked and counted but not
    /// kept. A later event (a far-off timestamp, say) then costs nothing, where ticking up to
    /// it could take the windows of years.
    pub(crate) fn stop_after(&mut self, t: i64) {
        self.horizon = Some(t);
    }

    /// Whether the clock has passed the time of [`Partitioner::stop_after`].
    pub(crate) fn past_horizon(&self) -> bool {
        self.clock.is_some_and(|clock| !self.starting && !self.wants(clock.next))
    }

    /// Whether a tick at `t` is wanted ([`Partitioner::stop_after`]).
    fn wants(&self, t: i64) -> bool {
        self.horizon.is_none_or(|horizon| t <= horizon)
    }

    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// `T_k` of the next window to be emitted, once it is known: after the first event (or
    /// `t0`), and with `controller = "occupancy"` once its start rule has fixed `T_0`.
    pub fn next_tick(&self) -> Option<i64> {
        self.clock.filter(|_| !self.starting).map(|clock| clock.next)
    }

    /// `t_start`, once the clock has started (at `t0`, or at the first event).
    pub fn clock_start(&self) -> Option<i64> {
        self.clock.map(|clock| clock.start)
    }

    /// How far past a tick the stream must be known before the tick is emitted: `dt_max`
    /// with `controller = "events"` (the tick waits for its successor), else 0.
    pub fn lookahead(&self) -> i64 {
        match self.config.controller {
            Controller::Events(_) => self.config.dt_max,
            _ => 0,
        }
    }

    /// The shortest window a stretch without events can have: `dt_max` with
    /// `controller = "events"`, else `dt_min`.
    pub fn idle_window(&self) -> i64 {
        match self.config.controller {
            Controller::Events(_) => self.config.dt_max,
            _ => self.config.dt_min,
        }
    }

    /// The earliest the next tick can be: [`Partitioner::next_tick`], else `t_start +
    /// dt_min` (`first`: the first event's time, if the clock has not started).
    fn earliest_next(&self, first: Option<i64>) -> Option<i64> {
        let dt_min = self.config.dt_min;
        match self.clock {
            Some(clock) if self.starting => Some(clock.start + dt_min),
            Some(clock) => Some(clock.next),
            None => first.map(|first| first.saturating_add(dt_min)),
        }
    }

    /// Appends a chunk and returns the windows it completes. A refused chunk changes nothing;
    /// nor does one completing more windows than could be allocated (after a long pause at
    /// short windows: advance through it in steps first).
    pub fn push(&mut self, events: &impl EventSource) -> Result<Vec<Window>, InputError> {
        self.check(events)?;
        let mut windows = Vec::new();
        if !events.is_empty() {
            let (first, last) = (events.t(0), events.t(events.len() - 1));
            self.check_room_until(last, Some(first))?;
            // The most this call can complete, one per dt_min, reserved as a test (a hot
            // pixel's patch steps at dt_min), since running out mid-call would abort; where
            // that cannot be had (after a long pause), the windows it really completes.
            let window_bytes = self.window_bytes();
            let fits = |most| can_allocate(most, window_bytes);
            let most = self.most_windows_until(last, Some(first), events.len());
            let (most, counted) = match fits(most) {
                true => (most, false),
                false => {
                    let mut windows = 0;
                    match self.dry_push(events, |_| windows += 1) {
                        true => (windows, true),
                        false => (most, false),
                    }
                }
            };
            if !fits(most) || windows.try_reserve_exact(most.min(1 << 20)).is_err() {
                return Err(match counted {
                    true => InputError::TooManyWindows { windows: most, window_bytes },
                    false => InputError::MaybeTooManyWindows { windows: most, window_bytes },
                });
            }
            self.check_growth(events.len())?;
        }
        self.accept(events, |tick| windows.push(tick.to_window()))?;
        Ok(windows)
    }

    /// Declares that no event earlier than `t` will come; returns the windows that completes.
    pub fn advance(&mut self, t: i64) -> Result<Vec<Window>, InputError> {
        self.usable()?;
        if (-TIME_LIMIT..=TIME_LIMIT).contains(&t) {
            self.check_room_until(t, None)?;
        }
        let mut windows = Vec::new();
        self.advance_with(t, |tick| windows.push(tick.to_window()))?;
        Ok(windows)
    }

    /// Ends the stream: returns the remaining windows, up to the first tick past the last event.
    pub fn flush(&mut self) -> Result<Vec<Window>, InputError> {
        let mut windows = Vec::new();
        self.flush_with(|tick| windows.push(tick.to_window()))?;
        Ok(windows)
    }

    /// Checks a chunk as [`Partitioner::push`] would, without accepting it.
    pub fn check(&self, events: &impl EventSource) -> Result<(), InputError> {
        self.usable()?;
        check_chunk(events, self.config.width, self.config.height, self.floor())
    }

    /// [`Partitioner::push`] that hands each completed tick to `visit` instead of copying it.
    pub fn push_with(&mut self, events: &impl EventSource, visit: impl FnMut(&Tick<'_>)) -> Result<(), InputError> {
        self.check(events)?;
        self.check_growth(events.len())?;
        self.accept(events, visit)
    }

    /// Appends a chunk that [`Partitioner::check`] accepted (here or as part of a larger
    /// checked stream), without checking it again; refused only once interrupted. A long
    /// chunk goes in pieces, so that a caller asking to stop is heard between them too.
    pub(crate) fn accept<S: EventSource>(
        &mut self,
        events: &S,
        mut visit: impl FnMut(&Tick<'_>),
    ) -> Result<(), InputError> {
        self.usable()?;
        for start in (0..events.len()).step_by(PIECE_EVENTS) {
            if start > 0 && crate::interrupt::requested() {
                self.interrupted = true;
                return Err(InputError::Interrupted);
            }
            if self.past_horizon() {
                self.passed += (events.len() - start) as u64;
                self.last_t = Some(events.t(events.len() - 1));
                return Ok(());
            }
            let piece = EventRange::new(events, start, (start + PIECE_EVENTS).min(events.len()));
            self.accept_piece(&piece, &mut visit)?;
        }
        Ok(())
    }

    fn accept_piece(&mut self, events: &impl EventSource, visit: impl FnMut(&Tick<'_>)) -> Result<(), InputError> {
        let (first, last) = (events.t(0), events.t(events.len() - 1));
        let config = &self.config;
        let clock = self.clock.get_or_insert_with(|| Self::start_clock(config, first));
        self.log.append(events, &self.grid, clock.next <= last);
        if let Some(occupancy) = &mut self.occupancy {
            occupancy.append(events);
        }
        self.last_t = Some(last);
        self.run(Until::Known(last.max(self.watermark.unwrap_or(last))), visit)
    }

    /// [`Partitioner::advance`] with a visitor.
    pub fn advance_with(&mut self, t: i64, visit: impl FnMut(&Tick<'_>)) -> Result<(), InputError> {
        self.usable()?;
        if !(-TIME_LIMIT..=TIME_LIMIT).contains(&t) {
            return Err(InputError::TimeRange { index: 0, t });
        }
        // A watermark below what is known already says nothing new.
        let watermark = self.watermark.map_or(t, |w| w.max(t));
        self.watermark = Some(watermark);
        self.run(Until::Known(watermark.max(self.last_t.unwrap_or(watermark))), visit)
    }

    /// [`Partitioner::flush`] with a visitor.
    pub fn flush_with(&mut self, visit: impl FnMut(&Tick<'_>)) -> Result<(), InputError> {
        self.usable()?;
        self.run(Until::End, visit)?;
        self.finished = true;
        Ok(())
    }

    /// Refuses every call once the stream is finished or was interrupted.
    pub(crate) fn usable(&self) -> Result<(), InputError> {
        match (self.finished, self.interrupted) {
            (_, true) => Err(InputError::WasInterrupted),
            (true, false) => Err(InputError::Finished),
            (false, false) => Ok(()),
        }
    }

    /// The lowest timestamp the next chunk may start with, and why.
    fn floor(&self) -> Option<Floor> {
        let candidates =
            [self.last_t.map(Floor::LastEvent), self.watermark.map(Floor::Watermark), self.t0.map(Floor::Start)];
        let value = |floor: &Floor| match *floor {
            Floor::LastEvent(t) | Floor::Watermark(t) | Floor::Start(t) | Floor::FilterLast(t) => t,
        };
        // The highest floor binds; on a tie the earlier reason (the last event) is named.
        candidates.into_iter().flatten().reduce(|best, next| if value(&next) > value(&best) { next } else { best })
    }

    /// Emits the ticks `until` allows; stopped between two, for good, when the caller asks.
    fn run(&mut self, until: Until, mut visit: impl FnMut(&Tick<'_>)) -> Result<(), InputError> {
        let Some(mut clock) = self.clock else { return Ok(()) };
        if self.starting && !self.start(&mut clock, until) {
            self.clock = Some(clock);
            return Ok(());
        }
        loop {
            if crate::interrupt::requested() {
                self.interrupted = true;
                break;
            }
            if !self.wants(clock.next) {
                break;
            }
            match until {
                Until::Known(known) if clock.next > known => break,
                Until::End => match self.last_t {
                    None => break,
                    // A tick past the last event was already emitted (after advance()).
                    Some(last) if clock.index > 0 && clock.previous > last => break,
                    _ => {}
                },
                _ => {}
            }
            let t_end = clock.next;
            // With a count of events, this tick waits for the next one (its t_next).
            let counted = match self.config.controller {
                Controller::Events(_) => match self.count_tick(t_end, until) {
                    Some(next) => Some(next),
                    None => break,
                },
                _ => None,
            };
            let reference = clock.reference_span(self.config.t_ref);
            let density = &mut self.density;
            (self.entered, self.left) =
                self.log.move_span((self.entered, t_end), (self.left, t_end - reference), |patch, by| {
                    density.shift(patch, by)
                });
            // L = max(G, T_k - T_prev): a patch never looks back less than the clock moved.
            let moved = t_end - clock.previous;
            let (min_step, longest) = match (&mut self.occupancy, counted) {
                (Some(occupancy), _) => {
                    self.density.update(&mut self.grid, &self.config, reference, moved, &mut self.lookback, false);
                    let (t, patches) = self.log.stream_from(occupancy.next());
                    occupancy.enter_below(t, patches, t_end);
                    occupancy.steps(&self.config, t_end, moved, &mut self.lookback)
                }
                (None, Some(next)) => {
                    self.density.update(&mut self.grid, &self.config, reference, moved, &mut self.lookback, false);
                    self.lookback.fill(moved);
                    (next - t_end, moved)
                }
                (None, None) => {
                    self.density.update(&mut self.grid, &self.config, reference, moved, &mut self.lookback, true)
                }
            };
            self.log.select(t_end, &self.lookback, longest, t_end.saturating_add(min_step), self.config.dt_max);
            let last = matches!(until, Until::End) && self.last_t.is_some_and(|last| t_end > last);
            let buckets = self.log.buckets();
            let tick = Tick {
                index: clock.index,
                t_end,
                t_prev: clock.previous,
                t_next: t_end + min_step,
                last,
                lookback: &self.lookback,
                density: self.density.smoothed(),
                selection: Selection::of_buckets(
                    &buckets,
                    &self.lookback,
                    t_end,
                    (self.log.lower_bound(t_end - longest), self.entered),
                    // One lookback for all: the window is every event of its range.
                    self.lookback.iter().all(|&lookback| lookback == longest),
                )
                .on(self.log.shared().pool()),
                rows: self.grid.rows,
                cols: self.grid.cols,
                sensor: Sensor {
                    width: self.config.width,
                    height: self.config.height,
                    patch_size: self.config.patch_size,
                },
                shared: self.log.shared(),
                start: t_end - longest,
            };
            visit(&tick);
            drop(buckets);
            clock.advance(min_step);
            self.forget(&clock);
            if last {
                break;
            }
        }
        self.clock = Some(clock);
        match self.interrupted {
            true => Err(InputError::Interrupted),
            false => Ok(()),
        }
    }

    /// Fixes `T_0` where it waits: with a count of events at [`Partitioner::count_tick`] of
    /// `t_start`; with the occupancy start rule at `max(t + 1, t_start + dt_min)` once after
    /// the event at `t` the filled patches hold half of the events, or at `t_start + dt_max` once no
    /// event before it can come. False while it cannot tell yet.
    fn start(&mut self, clock: &mut Clock, until: Until) -> bool {
        if let Controller::Events(_) = self.config.controller {
            let Some(first) = self.count_tick(clock.start, until) else { return false };
            clock.next = first;
            self.starting = false;
            return true;
        }
        let Some(occupancy) = &mut self.occupancy else { return true };
        let cap = clock.next;
        let (t, patches) = self.log.stream_from(occupancy.next());
        match occupancy.enter_until_half_filled(t, patches, cap) {
            Some(t) => clock.next = (t + 1).max(clock.start + self.config.dt_min),
            None => {
                let seen_past_cap = occupancy.next() < self.log.total();
                let known_past_cap = match until {
                    Until::Known(known) => known >= cap,
                    Until::End => true,
                };
                if !(seen_past_cap || known_past_cap) {
                    return false;
                }
            }
        }
        occupancy.started();
        self.starting = false;
        true
    }

    /// With `controller = "events"`, the tick after `from`: just after the `count`-th event at
    /// or after `from`, within `from + dt_min ..= from + dt_max`; `None` while that event may
    /// still come before `from + dt_max`.
    fn count_tick(&self, from: i64, until: Until) -> Option<i64> {
        let Controller::Events(count) = self.config.controller else { return None };
        let (earliest, latest) = (from + self.config.dt_min, from + self.config.dt_max);
        let counted = self.log.lower_bound(from).saturating_add(count - 1);
        if let Some(t) = self.log.time_of(counted) {
            return Some((t + 1).clamp(earliest, latest));
        }
        match until {
            Until::End => Some(latest),
            Until::Known(known) => (known >= latest).then_some(latest),
        }
    }

    /// Drops what no future tick can read: a future window looks back at most `dt_max` (both
    /// G and the clock's step are <= dt_max) and the counts still have to subtract the events
    /// from `left` on. Live windows still reading the buckets keep their events there for
    /// another `dt_max` (or [`HOLD_EVENTS`]) at most; older ones get a copy (see
    /// [`crate::retrieval::lease`]).
    fn forget(&mut self, clock: &Clock) {
        let keep_from = clock.next.saturating_sub(self.config.dt_max);
        let keep = self.left.min(self.log.lower_bound(keep_from));
        let recent_from = self.log.total().saturating_sub(self.hold);
        let leased_from = self.log.shared().release(keep_from.saturating_sub(self.config.dt_max), recent_from);
        self.log.drop_before(keep, keep_from.min(leased_from));
    }
}
