//! The event buffer, kept twice over in the orders the two jobs need: the stream order for
//! the clock's counts (events enter and leave `[T - R, T)` in time order, so a cursor over a
//! stream-ordered log touches each event twice in all) and the patch order of
//! [`super::buckets`] for retrieval. Both drop what no future tick can need (the buckets also
//! keep what live windows still read, see [`super::lease`]), reusing their memory in place
//! rather than allocating per tick, and a dropped log leaves its memory to the next one
//! (bounded; see [`crate::recycle`]).

use std::sync::{Arc, RwLockReadGuard};

use super::bands::{Grouped, Split, Sweep};
use super::buckets::{Buckets, Event};
use super::lease::Shared;
use super::tally::{self, Tally};
use crate::recycle::Spare;
#[cfg(test)]
use crate::EventsView;
use crate::{EventSource, Grid};

/// The buffered events of a stream.
#[derive(Debug)]
pub struct EventLog {
    /// Stream order: timestamps and patches of the events from global index `offset` on
    /// (those before `start` are dead and wait to be compacted away).
    t: Vec<i64>,
    patch: Vec<u32>,
    offset: u64,
    start: usize,
    /// The buckets, shared with the windows that still read their events from them.
    shared: Arc<Shared>,
    /// False for a clock-only log (counting ticks): the buckets stay empty, since no window
    /// of it is ever read.
    retrieval: bool,
    /// The next trim's share of the buckets.
    sweep: Sweep,
    /// Patches of the grid.
    patches: usize,
    /// Where the buckets' work runs: on the calling thread, or in bands on workers.
    split: Split,
    /// Appended events not yet in their buckets, in stream order: small chunks wait here
    /// until there are enough of them to go in grouped (see [`EventLog::append`]).
    staged: Vec<Pixel>,
    /// Scratch for ticks that move many events (see [`super::tally`]).
    tally: Tally,
    /// Whether its memory goes to the next log once it is dropped (not a short-lived copy's,
    /// which would take the place of a real log's).
    recycled: bool,
}

/// A staged event's pixel and polarity: its timestamp and patch are the log's, and its
/// global index its place there (the staged events are always the log's newest).
#[derive(Debug, Clone, Copy, Default)]
struct Pixel {
    x: u16,
    y: u16,
    p: u8,
}

impl EventLog {
    /// A log that only feeds the clock's counts (`retrieval = false`) or also the windows.
    #[cfg(test)]
    pub fn with_retrieval(patches: usize, retrieval: bool) -> Self {
        Self::in_storage(patches, retrieval, SPARE.take().unwrap_or_default(), Split::One(Default::default()))
    }

    /// [`EventLog::with_retrieval`] whose buckets are worked on `threads` threads (see
    /// [`super::bands`]); the error says why the threads could not start.
    pub fn with_threads(patches: usize, retrieval: bool, threads: usize) -> Result<Self, String> {
        let split = Split::new(if retrieval { threads } else { 1 }, patches)?;
        Ok(Self::in_storage(patches, retrieval, SPARE.take().unwrap_or_default(), split))
    }

    fn in_storage(patches: usize, retrieval: bool, storage: Storage, mut split: Split) -> Self {
        let Storage { t, patch, buckets, grouped, bits, staged, tally } = storage;
        split.give_grouped(grouped);
        EventLog {
            retrieval,
            t,
            patch,
            offset: 0,
            start: 0,
            shared: Arc::new(Shared::new(
                if retrieval { Buckets::new(patches, buckets, bits) } else { Buckets::none(buckets, bits) },
                split.pool(),
            )),
            sweep: Sweep { phase: 0, phases: patches.div_ceil(SWEEP_SHARE).clamp(1, SWEEP_PHASES) },
            patches,
            split,
            staged,
            tally,
            recycled: true,
        }
    }

    /// A log that only feeds the clock's counts, holding this log's events from global index
    /// `from` on (held): what a dry run reads (`partition/dry.rs`). `None` if their copy
    /// could not be allocated.
    pub(crate) fn clock_copy(&self, from: u64) -> Option<Self> {
        let at = (from - self.offset) as usize;
        let mut log = Self::in_storage(self.patches, false, Storage::default(), Split::One(Default::default()));
        log.recycled = false;
        log.t.try_reserve_exact(self.t.len() - at).ok()?;
        log.patch.try_reserve_exact(self.t.len() - at).ok()?;
        log.t.extend_from_slice(&self.t[at..]);
        log.patch.extend_from_slice(&self.patch[at..]);
        log.offset = from;
        Some(log)
    }

    pub fn buckets(&self) -> RwLockReadGuard<'_, Buckets> {
        self.shared.read()
    }

    /// The threads the buckets are worked on.
    pub fn threads(&self) -> usize {
        self.split.threads()
    }

    pub(crate) fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    /// Grows the stream-ordered columns (and the staging, where `events` may be staged) to
    /// take `events` more, as appending them would: false where the process has no room for
    /// that (the columns double as they grow, one large block each), with nothing else changed.
    pub fn reserve(&mut self, events: usize) -> bool {
        self.t.try_reserve(events).is_ok()
            && self.patch.try_reserve(events).is_ok()
            && (!self.stages(events, false) || self.staged.try_reserve(events).is_ok())
    }

    /// The buffer's bytes per held event at most: the stream-ordered timestamp and patch, and
    /// with retrieval the bucket's 24-byte event three times over (its grouping scratch, with
    /// a 4-byte patch there, and the bucket's old and new memory while it doubles).
    pub fn bytes_per_event(&self) -> usize {
        let column = std::mem::size_of::<i64>() + std::mem::size_of::<u32>();
        let retrieval = 3 * std::mem::size_of::<Event>() + std::mem::size_of::<u32>();
        column + if self.retrieval { retrieval } else { 0 }
    }

    /// Events ever appended: the global index the next event gets.
    pub fn total(&self) -> u64 {
        self.offset + self.t.len() as u64
    }

    /// Events still held: the larger of the stream-ordered log and the buckets (each trims
    /// on its own schedule).
    pub fn held(&self) -> u64 {
        ((self.t.len() - self.start) as u64).max(self.buckets().held)
    }

    /// Appends a checked chunk in stream order; `ticks`: the pending tick falls within the
    /// chunk, so that this call's ticks take any staged events into the buckets at once.
    pub fn append(&mut self, events: &impl EventSource, grid: &Grid, ticks: bool) {
        let first = self.t.len();
        // One column at a time over an exact-size range: each loop keeps its length in a
        // register, where one loop pushing to both vectors reloaded both from memory.
        self.t.extend((0..events.len()).map(|i| events.t(i)));
        self.patch.extend((0..events.len()).map(|i| grid.patch_of(events.x(i), events.y(i))));
        if !self.retrieval {
            return;
        }
        let global = self.offset + first as u64;
        if !self.stages(events.len(), ticks) {
            return fill_buckets(&self.shared, &mut self.split, events, &self.patch[first..], global);
        }
        // A chunk of a few events per patch or fewer (a live camera's millisecond on a large
        // sensor) would pay a cold bucket tail for nearly every event; staged until there are
        // many per patch, the tails' misses are shared by more events each (see `unstage`
        // for a tick before).
        self.staged.extend((0..events.len()).map(|i| Pixel {
            x: events.x(i),
            y: events.y(i),
            p: u8::from(events.p(i) > 0),
        }));
        if self.staged.len() >= self.stage_limit() {
            self.unstage();
        }
    }

    /// Whether a chunk of `events` waits in the staging (see [`EventLog::append`]): below the
    /// staging's limit, unless it holds an event per patch and a tick would take it at once
    /// (staged for nothing, where the recording's ticks come often).
    fn stages(&self, events: usize, ticks: bool) -> bool {
        let straight = events >= self.stage_limit() || ticks && events >= self.patches;
        self.retrieval && !(self.staged.is_empty() && straight)
    }

    /// The most events staged before they are grouped into their buckets.
    fn stage_limit(&self) -> usize {
        (STAGED_PER_PATCH * self.patches).min(STAGED_MOST)
    }

    /// Moves the staged events into their buckets (every bucket read or trimmed holds only
    /// events the tick entered: it is done before each tick's events enter). A tick that comes
    /// before `append`'s limit takes them as one chunk, by the buckets' rule for any chunk:
    /// grouped from one event per patch on (see `bands::append_band`), else one at a time.
    fn unstage(&mut self) {
        if self.staged.is_empty() {
            return;
        }
        let first = self.t.len() - self.staged.len();
        let staged = Staged { pixels: &self.staged, t: &self.t[first..] };
        fill_buckets(&self.shared, &mut self.split, &staged, &self.patch[first..], self.offset + first as u64);
        self.staged.clear();
    }

    /// Positions in the stream-ordered log of the events from global index `from` on whose
    /// timestamp is below `limit`.
    pub(super) fn run_below(&self, from: u64, limit: i64) -> std::ops::Range<usize> {
        let first = (from - self.offset) as usize;
        first..first + self.t[first..].partition_point(|&t| t < limit)
    }

    /// Moves the clock's reference span `[T - R, T)` on to tick `t_end`: the events from
    /// global index `entered` on below `t_end` enter it, and their buckets' entered parts
    /// (they become selectable), and those from `left` on below `leave_below` leave it.
    /// `shift(patch, by)` is told each patch's change in events inside the span: once per
    /// patch where the tick moves many (see [`super::tally`]), else `+1` or `-1` per event.
    /// Returns the new `(entered, left)`.
    pub fn move_span(
        &mut self,
        (entered, t_end): (u64, i64),
        (left, leave_below): (u64, i64),
        shift: impl FnMut(usize, i64),
    ) -> (u64, u64) {
        let (entering, leaving) = (self.run_below(entered, t_end), self.run_below(left, leave_below));
        // A clock-only log's event costs one read-modify-write, what a tally's count costs.
        let tallied = self.retrieval && tally::pays(entering.len() + leaving.len(), self.patches);
        self.move_runs(entering, leaving, tallied, shift)
    }

    /// [`EventLog::move_span`] of the events at positions `entering` and `leaving`, by tally
    /// (where `tallied` and the log has buckets) or event by event.
    pub(super) fn move_runs(
        &mut self,
        entering: std::ops::Range<usize>,
        leaving: std::ops::Range<usize>,
        tallied: bool,
        mut shift: impl FnMut(usize, i64),
    ) -> (u64, u64) {
        let entered = self.offset + entering.start as u64;
        let moved = (self.offset + entering.end as u64, self.offset + leaving.end as u64);
        if self.retrieval {
            self.unstage();
        }
        let mut buckets = self.retrieval.then(|| self.shared.write());
        let tracking = buckets.as_ref().is_some_and(|buckets| buckets.tracking);
        let (patches, t) = (&self.patch[entering.clone()], &self.t[entering]);
        let leaving = &self.patch[leaving];
        match buckets.as_mut() {
            Some(buckets) if tallied => {
                self.tally.count(self.patches, (patches, t), leaving, self.split.banded_pool());
                self.tally.apply(&mut buckets.whole().0, tracking, shift);
            }
            by_event => {
                match by_event {
                    Some(buckets) => Split::enter(buckets, patches, t, |patch| shift(patch, 1)),
                    None => patches.iter().for_each(|&patch| shift(patch as usize, 1)),
                }
                leaving.iter().for_each(|&patch| shift(patch as usize, -1));
            }
        }
        // Every entering event is selected (see [`super::buckets::Band::enter`]).
        if let Some(buckets) = buckets.as_mut().filter(|_| tracking) {
            buckets.selected.bits.set_range(entered, moved.0);
        }
        moved
    }

    /// Makes the pending tick `t_end`'s selection the windows `[t_end - lookback, t_end)`,
    /// once its events entered (`longest`: the longest of `lookback`; `next`: the next tick;
    /// `dt_max`: the longest lookback of any later tick).
    pub fn select(&mut self, t_end: i64, lookback: &[i64], longest: i64, next: i64, dt_max: i64) {
        if self.retrieval {
            // No window reads a bit below the first word of its selection's range, this
            // tick's (from `t_end - longest`) or a later one's (from `next - dt_max` at the
            // least): bits of events older than both may stay set when they leave.
            let word_floor = |global: u64| global - global % 64;
            let now = word_floor(self.lower_bound(t_end - longest));
            let later = word_floor(self.lower_bound(next.saturating_sub(dt_max)));
            let unread_before = self.time_at(now.min(later));
            let floor = || {
                let floor = self.lower_bound(t_end.saturating_sub(dt_max));
                (floor - floor % 64, self.total())
            };
            let mut buckets = self.shared.write();
            if buckets.starts_tracking() {
                buckets.start_tracking(t_end, lookback, floor());
            } else if buckets.tracking {
                self.split.select(&mut buckets, t_end, lookback, unread_before);
            }
        }
    }

    /// Timestamp of the event of global index `global`: every event older than it comes
    /// before it in the stream (`i64::MIN` if it is no longer held, `i64::MAX` if it has not
    /// come yet).
    fn time_at(&self, global: u64) -> i64 {
        match global.checked_sub(self.offset).map(|at| at as usize) {
            Some(at) if at >= self.start => self.t.get(at).copied().unwrap_or(i64::MAX),
            _ => i64::MIN,
        }
    }

    /// The timestamps and patches of the events from global index `from` on (held: at or
    /// after every `keep` given to [`EventLog::drop_before`]).
    pub fn stream_from(&self, from: u64) -> (&[i64], &[u32]) {
        let at = (from - self.offset) as usize;
        (&self.t[at..], &self.patch[at..])
    }

    /// Timestamp of the held event of global index `global`, if it is held.
    pub fn time_of(&self, global: u64) -> Option<i64> {
        let at = usize::try_from(global.checked_sub(self.offset)?).ok()?;
        (at >= self.start).then(|| self.t.get(at).copied()).flatten()
    }

    /// Global index of the first held event with `t >= value` (`total` if none).
    pub fn lower_bound(&self, value: i64) -> u64 {
        self.offset + (self.start + self.t[self.start..].partition_point(|&t| t < value)) as u64
    }

    /// Forgets the events before global index `keep` in stream order, and before time
    /// `keep_from` in a share of the buckets: all of them on grids up to [`SWEEP_SHARE`]
    /// patches, else about that many, and at least every bucket once per [`SWEEP_PHASES`] calls
    /// (a check is O(1) but touches the bucket).
    pub fn drop_before(&mut self, keep: u64, keep_from: i64) {
        self.start = self.start.max((keep.saturating_sub(self.offset) as usize).min(self.t.len()));
        // Compact once the dead prefix is the larger half: amortized O(1) per event.
        if self.start > 4096 && 2 * self.start > self.t.len() {
            self.t.drain(..self.start);
            self.patch.drain(..self.start);
            self.offset += self.start as u64;
            self.start = 0;
        }
        if !self.retrieval {
            return;
        }
        let mut buckets = self.shared.write();
        if buckets.tracking {
            buckets.selected.bits.forget_before(keep);
        }
        let dead = self.split.trim(&mut buckets, self.sweep, keep_from);
        buckets.held -= dead;
        self.sweep.phase = (self.sweep.phase + 1) % self.sweep.phases;
    }
}

/// The memory of a dropped [`EventLog`], emptied: the next log fills warm pages, and its
/// buckets start with the capacities the last recording's patches grew to.
#[derive(Default)]
struct Storage {
    t: Vec<i64>,
    patch: Vec<u32>,
    buckets: Vec<Vec<Event>>,
    grouped: Grouped,
    bits: Vec<u64>,
    staged: Vec<Pixel>,
    tally: Tally,
}

static SPARE: Spare<Storage> = Spare::new();

/// A trim visits about this many patches of a larger grid, in at most [`SWEEP_PHASES`]
/// turns (see [`Sweep`]).
const SWEEP_SHARE: usize = 1024;
const SWEEP_PHASES: usize = 8;

/// Chunks are staged until they hold this many events per patch of the grid, or
/// `STAGED_MOST` (the staging buffer and the grouping's scratch stay bounded on a huge grid,
/// whose chunks smaller than the grid still go in one by one, by the buckets' own rule).
const STAGED_PER_PATCH: usize = 16;
const STAGED_MOST: usize = 1 << 20;

/// Appends `events` (global indices from `global` on, `patches` theirs) to their buckets (see
/// [`Split::append`]).
fn fill_buckets(shared: &Shared, split: &mut Split, events: &impl EventSource, patches: &[u32], global: u64) {
    let mut buckets = shared.write();
    buckets.held += events.len() as u64;
    if buckets.tracking {
        buckets.selected.bits.cover(global + events.len() as u64);
    }
    split.append(&mut buckets, events, patches, global);
}

/// Staged events as a source for the buckets' append: their pixels, and their timestamps in
/// the log.
struct Staged<'a> {
    pixels: &'a [Pixel],
    t: &'a [i64],
}

impl EventSource for Staged<'_> {
    fn len(&self) -> usize {
        self.pixels.len()
    }
    fn x(&self, index: usize) -> u16 {
        self.pixels[index].x
    }
    fn y(&self, index: usize) -> u16 {
        self.pixels[index].y
    }
    fn t(&self, index: usize) -> i64 {
        self.t[index]
    }
    fn p(&self, index: usize) -> u8 {
        self.pixels[index].p
    }
    fn for_each(&self, mut visit: impl FnMut(u16, u16, i64, u8)) {
        self.pixels.iter().zip(self.t).for_each(|(pixel, &t)| visit(pixel.x, pixel.y, t, pixel.p));
    }
}

impl Storage {
    fn bytes(&self) -> usize {
        use std::mem::size_of;
        let events = self.buckets.iter().map(Vec::capacity).sum::<usize>();
        let headers = self.buckets.capacity() * size_of::<Vec<Event>>();
        self.t.capacity() * 8
            + self.patch.capacity() * 4
            + events * size_of::<Event>()
            + headers
            + self.grouped.bytes()
            + self.bits.capacity() * 8
            + self.staged.capacity() * size_of::<Pixel>()
            + self.tally.bytes()
    }
}

impl Drop for EventLog {
    fn drop(&mut self) {
        // Windows still reading the buckets copy their events out first.
        self.shared.release(i64::MAX, u64::MAX);
        if self.recycled {
            let storage = self.take_storage();
            let bytes = storage.bytes();
            SPARE.give(storage, bytes);
        }
    }
}

impl EventLog {
    /// Moves the log's memory out, emptied.
    fn take_storage(&mut self) -> Storage {
        let mut buckets = self.shared.write();
        let mut storage = Storage {
            t: std::mem::take(&mut self.t),
            patch: std::mem::take(&mut self.patch),
            buckets: std::mem::take(&mut buckets.events),
            grouped: self.split.take_grouped(),
            staged: std::mem::take(&mut self.staged),
            bits: std::mem::take(&mut buckets.selected.bits.words),
            tally: std::mem::take(&mut self.tally),
        };
        drop(buckets);
        storage.t.clear();
        storage.patch.clear();
        storage.staged.clear();
        storage.buckets.iter_mut().for_each(Vec::clear);
        storage
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::retrieval::buckets::FIRST_ROOM;
    use crate::Config;

    #[test]
    fn buckets_hold_each_patch_in_time_order() {
        let grid = Grid::new(&Config::new(8, 4).unwrap());
        let mut log = EventLog::with_retrieval(grid.patches(), true);
        let n = 10_000;
        let x: Vec<u16> = (0..n).map(|i| if i % 2 == 0 { 1 } else { 5 }).collect();
        let y = vec![0u16; n];
        let t: Vec<i64> = (0..n as i64).collect();
        let p = vec![1u8; n];
        log.append(&EventsView::from_slices(&x, &y, &t, &p), &grid, true);
        assert_eq!((log.total(), log.held()), (n as u64, n as u64));
        let mut seen = 0;
        assert_eq!(log.move_span((0, 20), (0, 0), |_, by| seen += by), (20, 0));
        assert_eq!(seen, 20);
        assert_eq!(log.buckets().entered[1], 10);
        // Events 13, 15, 17, 19 of patch 1 have t >= 12 and t < 20.
        let run: Vec<u64> = log.buckets().between(1, 12, None).iter().map(|event| event.global).collect();
        assert_eq!(run, vec![13, 15, 17, 19]);
        assert_eq!(log.lower_bound(4_000), 4_000);
        assert_eq!(log.lower_bound(i64::MAX), n as u64);
        assert_eq!(log.move_span((20, 20), (5, 20), |_, by| seen += by), (20, 20));
        assert_eq!(seen, 5);
    }

    #[test]
    fn a_log_in_recycled_storage_starts_empty() {
        let grid = Grid::new(&Config::new(16, 8).unwrap());
        let n = 5_000;
        let x: Vec<u16> = (0..n).map(|i| (i % 16) as u16).collect();
        let y: Vec<u16> = (0..n).map(|i| (i % 7) as u16).collect();
        let t: Vec<i64> = (0..n as i64).collect();
        let p = vec![1u8; n];
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let fill = |log: &mut EventLog| {
            log.append(&events, &grid, true);
            log.move_span((0, 4_000), (0, 0), |_, _| {});
        };
        let mut used = EventLog::with_retrieval(grid.patches(), true);
        fill(&mut used);
        let storage = used.take_storage();
        assert!(storage.bytes() >= n * (12 + std::mem::size_of::<Event>()));
        // A grid of another size: buckets are added or dropped to fit.
        for patches in [grid.patches(), 3, grid.patches() + 5] {
            let storage = Storage { buckets: storage.buckets.clone(), ..Storage::default() };
            let recycled = EventLog::in_storage(patches, true, storage, Split::One(Default::default()));
            assert_eq!((recycled.total(), recycled.held(), recycled.buckets().events.len()), (0, 0, patches));
            assert!((0..patches).all(|patch| recycled.buckets().between(patch, i64::MIN, None).is_empty()));
        }
        let mut recycled = EventLog::in_storage(grid.patches(), true, storage, Split::One(Default::default()));
        let mut fresh = EventLog::with_retrieval(grid.patches(), true);
        fill(&mut recycled);
        fill(&mut fresh);
        for patch in 0..grid.patches() {
            assert_eq!(recycled.buckets().between(patch, 1_000, None), fresh.buckets().between(patch, 1_000, None));
        }
        assert_eq!((recycled.total(), recycled.held()), (fresh.total(), fresh.held()));
    }

    /// Runs that leave whole keep their bits only when no window will read them again: B's
    /// burst leaves its 100 us window at once, below this tick's range, but E's window later
    /// grows to `dt_max` and the ticks' ranges reach back over the burst, which must not show
    /// up as selected.
    #[test]
    fn runs_leaving_whole_never_show_up_again() {
        // Patches B C E in a row, kernel 1, alpha 1 and a tiny gamma: a patch with an event in
        // the last t_ref looks back dt_min, any other dt_max. C is dense throughout, B has a
        // burst at 12 ms and an event every 2 ms after it, E is dense until 14 ms only.
        let config = Config {
            patch_size: 4,
            kernel: 1,
            alpha: 1.0,
            gamma: 1e-9,
            t_ref: 5_000,
            dt_min: 100,
            dt_max: 20_000,
            ..Config::new(12, 4).unwrap()
        };
        let mut stream: Vec<(i64, u16)> = (0..40_000).map(|t| (t, 5)).collect();
        stream.extend((0..2_800).map(|i| (i * 5 + 2, 9)));
        stream.extend((0..6).map(|i| (11_950 + i * 10, 1)));
        stream.extend((0..14).map(|i| (13_000 + i * 2_000, 1)));
        stream.sort();
        let (t, x): (Vec<i64>, Vec<u16>) = stream.into_iter().unzip();
        let (y, p) = (vec![0u16; t.len()], vec![1u8; t.len()]);
        let mut partitioner = crate::Partitioner::new(config, None).unwrap();
        let (mut checked, mut reached_back) = (0, false);
        let mut check = |tick: &crate::Tick<'_>| {
            let selected: Vec<i64> = (0..t.len())
                .filter(|&i| t[i] < tick.t_end && t[i] >= tick.t_end - tick.lookback[usize::from(x[i]) / 4])
                .map(|i| i as i64)
                .collect();
            assert_eq!(tick.selection.indices(), selected, "tick {} at {}", tick.index, tick.t_end);
            reached_back |= tick.lookback == [100, 100, 20_000] && tick.t_end < 31_900;
            checked += 1;
        };
        for start in (0..t.len()).step_by(997) {
            let end = (start + 997).min(t.len());
            let chunk = EventsView::from_slices(&x[start..end], &y[start..end], &t[start..end], &p[start..end]);
            partitioner.push_with(&chunk, &mut check).unwrap();
        }
        partitioner.flush_with(&mut check).unwrap();
        assert!(
            checked > 300 && reached_back,
            "{checked} ticks; E's window reached back over B's burst: {reached_back}"
        );
    }

    /// A burst wandering over the sensor, a patch at a time, over a trickle in every patch:
    /// the buckets' room follows what they hold. Each burst's room goes within a few trims
    /// of its events dying, never piling up over the patches it passed, and once only the
    /// trickle is left every bucket is back to a trickle's room.
    #[test]
    fn a_wandering_bursts_room_is_given_back() {
        let grid = Grid::new(&Config::new(64, 64).unwrap());
        let patches = grid.patches();
        let mut log = EventLog::with_retrieval(patches, true);
        let (burst, span) = (2_000, 5_000);
        let room = |log: &EventLog| log.buckets().events.iter().map(Vec::capacity).sum::<usize>();
        let (mut entered, mut most) = (0, 0);
        for ms in 0..patches as i64 + 40 {
            // A trickle event in every patch, then (for a lap of the grid) a burst in one.
            let mut events: Vec<(i64, u16, u16)> = (0..patches as u16).map(|i| (0, i % 16 * 4, i / 16 * 4)).collect();
            if ms < patches as i64 {
                let (x, y) = (ms as u16 % 16 * 4, ms as u16 / 16 * 4);
                events.extend((0..burst).map(|i| (1 + i as i64 % 998, x + i as u16 % 4, y + i as u16 / 4 % 4)));
            }
            events.sort_unstable();
            let t: Vec<i64> = events.iter().map(|event| ms * 1_000 + event.0).collect();
            let (x, y): (Vec<u16>, Vec<u16>) = events.iter().map(|event| (event.1, event.2)).unzip();
            log.append(&EventsView::from_slices(&x, &y, &t, &vec![1; t.len()]), &grid, true);
            let now = (ms + 1) * 1_000;
            entered = log.move_span((entered, now), (entered, i64::MIN), |_, _| {}).0;
            log.drop_before(log.lower_bound(now - span), now - span);
            most = most.max(room(&log));
        }
        // At most a few bursts' room at once (each burst lives `span` and is given back a few
        // trims later), against a lap's worth of bursts had none been.
        assert!(most < 16 * 2 * burst, "room for {most} events");
        assert!(room(&log) <= patches * 4 * FIRST_ROOM, "{} after the bursts", room(&log));
    }

    #[test]
    fn dropping_keeps_what_later_ticks_read() {
        let grid = Grid::new(&Config::new(8, 4).unwrap());
        let mut log = EventLog::with_retrieval(grid.patches(), true);
        let n = 10_000;
        let (x, y, p) = (vec![1u16; n], vec![0u16; n], vec![0u8; n]);
        let t: Vec<i64> = (0..n as i64).collect();
        log.append(&EventsView::from_slices(&x, &y, &t, &p), &grid, true);
        log.move_span((0, 9_000), (0, 0), |_, _| {});
        for _ in 0..8 {
            log.drop_before(8_000, 8_500);
        }
        assert_eq!(log.held(), 2_000);
        assert_eq!(log.lower_bound(0), 8_000);
        let buckets = log.buckets();
        assert_eq!(buckets.events[0][0].t, 8_500);
        assert_eq!(buckets.entered[0], 500);
        assert_eq!(buckets.between(0, 8_990, None).len(), 10);
        // A window whose entered events ended at 8_995 (event 8_995 of the patch, of which
        // 8_500 are trimmed), read after later ticks entered more.
        let mut ends = Vec::new();
        buckets.ends(&mut ends);
        assert_eq!(ends[0], 9_000);
        let late: Vec<i64> = buckets.between(0, 8_990, Some(8_995)).iter().map(|event| event.t).collect();
        assert_eq!(late, vec![8_990, 8_991, 8_992, 8_993, 8_994]);
        // Nothing entered since: answered from the newest entered timestamp (8999).
        assert!(buckets.between(0, 9_000, None).is_empty());
        assert_eq!(buckets.between(0, 8_999, None).len(), 1);
        assert!(buckets.between(1, i64::MIN, None).is_empty(), "a patch that never had an event");
    }
}
