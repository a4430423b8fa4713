//! The event buffer, kept twice over in the orders the two jobs need.
//!
//! The clock's counts need the stream order: events enter and leave `[T - R, T)` in time order,
//! so a cursor over a stream-ordered log touches each event twice in all. Retrieval needs the
//! patch order: each patch's events sit in a bucket of their own, in time order, so a window's
//! selection of a patch is one contiguous run at the bucket's tail, read sequentially. The
//! pending tick's runs are kept from tick to tick (each patch's window start, moved over just
//! the events that join or leave, and one bit per event for the ascending indices; see
//! [`Selected`]); a window read after later ticks finds its runs by stepping back over just
//! its selected events (SPEC.md section 8: O(patches + selected), never a rescan of the
//! longest lookback). Both drop what no future tick can need
//! (the buckets also keep what live windows still read, see [`crate::lease`]), reusing their
//! memory in place rather than allocating per tick, and a dropped log leaves its memory to
//! the next one (bounded; see [`crate::recycle`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, RwLockReadGuard};

use crate::lease::Shared;
use crate::recycle::Spare;
#[cfg(test)]
use crate::EventsView;
use crate::{EventSource, Grid};

/// One buffered event as a bucket holds it: everything a window needs, in one 24-byte record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Event {
    pub t: i64,
    /// Position in the stream (0 = first event ever pushed).
    pub global: u64,
    pub x: u16,
    pub y: u16,
    /// 0 (OFF) or 1 (ON).
    pub p: u8,
}

/// Each patch's buffered events in time order, and how many of them lie before the pending
/// tick `T_k` (the rest arrived ahead of the clock).
#[derive(Debug, Default)]
pub struct Buckets {
    events: Vec<Vec<Event>>,
    entered: Vec<usize>,
    /// Per patch, the timestamp of its newest entered event (`i64::MIN` before the first): a
    /// patch with nothing since a window's start is answered from this dense array, without a
    /// cache miss into its bucket (most patches, at fine ticks on a large grid).
    newest: Vec<i64>,
    /// Per patch, the events trimmed from its bucket's front so far.
    dropped: Vec<u64>,
    /// Per patch, the timestamp of its bucket's middle event when last looked at: the bucket
    /// cannot be half dead before the trims' limit passes it (appends only move the middle
    /// to later events), so most trim checks read this dense array and not the bucket.
    middle: Vec<i64>,
    /// The pending tick's selection, kept up to date from tick to tick once `tracking` (see
    /// [`Selected`]); before, a tick's runs are found by stepping back from each patch's
    /// newest. Tracking costs about a third of a tick's work and pays for itself only when
    /// the windows' indices (or records, or sizes) are read, so it starts at the first tick
    /// after one of those was `wanted`, and never for a log whose windows are only rendered.
    selected: Selected,
    tracking: bool,
    wanted: AtomicBool,
    /// Events in all buckets together.
    held: u64,
}

/// The pending tick's selection, kept as each patch's window start and one bit per event.
///
/// Consecutive windows overlap (each event of the looped sparklers is selected by 5.6 of
/// them), but from one tick to the next only the starts of a few patches move (one in 40
/// there) and each event joins once, as it enters, and leaves once (sparklers x10: 5.2 M
/// events, 5.18 M leaves, 55 k joins again as a lookback grew): following the moves costs
/// about one read of each event, where finding every window's runs again cost 5.6. The bits
/// give a tick's ascending indices without visiting its events.
#[derive(Debug, Clone, Default)]
pub(crate) struct Selected {
    /// Per patch, where its window starts, counted from the patch's first event ever like
    /// [`Buckets::ends`]: its entered events from there on are selected.
    starts: Vec<u64>,
    /// Per patch, the timestamp of the event at its start (`i64::MAX` if none is entered),
    /// and of the one before it (`i64::MIN` if none is held): the start stays while the new
    /// window start lies in between, which is checked from these two dense arrays alone.
    first: Vec<i64>,
    before: Vec<i64>,
    /// Bit `g - base` is set iff the event of global index `g` is selected (`base` is a
    /// multiple of 64; the bits of events before it are gone, none of them can be selected).
    bits: Vec<u64>,
    base: u64,
}

impl Selected {
    fn new(patches: usize, bits: Vec<u64>) -> Self {
        Selected {
            starts: vec![0; patches],
            first: vec![i64::MAX; patches],
            before: vec![i64::MIN; patches],
            bits,
            base: 0,
        }
    }

    #[inline]
    fn set(&mut self, global: u64) {
        let bit = global - self.base;
        self.bits[(bit / 64) as usize] |= 1 << (bit % 64);
    }

    /// Clears an event's bit; the bits before `base` are gone already.
    #[inline]
    fn clear(&mut self, global: u64) {
        if let Some(bit) = global.checked_sub(self.base) {
            self.bits[(bit / 64) as usize] &= !(1 << (bit % 64));
        }
    }

    /// A patch's first `dead` entered events (of `entered`, counted from `dropped`) are about
    /// to be trimmed, none of them selected by a later tick: its start moves past those still
    /// selected now, and nothing before it is held any more.
    fn forget(&mut self, patch: usize, entered: &[Event], dropped: u64, dead: usize) {
        let start = (self.starts[patch] - dropped) as usize;
        if start < dead {
            entered[start..dead].iter().for_each(|event| self.clear(event.global));
            self.starts[patch] = dropped + dead as u64;
            self.first[patch] = entered.get(dead).map_or(i64::MAX, |event| event.t);
        }
        if start <= dead {
            self.before[patch] = i64::MIN;
        }
    }

    /// Puts a patch's window start at position `start` of its `entered` events (counted from
    /// `dropped`), with the timestamps at and before it.
    #[inline]
    fn place(&mut self, patch: usize, entered: &[Event], dropped: u64, start: usize) {
        self.starts[patch] = dropped + start as u64;
        self.first[patch] = entered.get(start).map_or(i64::MAX, |event| event.t);
        self.before[patch] = if start > 0 { entered[start - 1].t } else { i64::MIN };
    }

    /// Room for the bits of the events before global index `total`.
    fn cover(&mut self, total: u64) {
        let words = (total - self.base).div_ceil(64) as usize;
        if words > self.bits.len() {
            self.bits.resize(words, 0);
        }
    }

    /// Forgets the bits of the events before global index `keep` (none of which a future
    /// tick selects) once they are the larger half: amortized O(1) per event, as the log.
    fn forget_before(&mut self, keep: u64) {
        let dead = ((keep.saturating_sub(self.base) / 64) as usize).min(self.bits.len());
        if dead > 64 && 2 * dead > self.bits.len() {
            self.bits.drain(..dead);
            self.base += 64 * dead as u64;
        }
    }

    /// The words holding the bits of global indices `[lo, hi)`, and the global index of the
    /// first word's bit 0. Bits outside the range but in those words are clear: no event there
    /// is selected (and a clock-only log, which selects nothing, has no bits at all). Bits
    /// below the first word may be stale (see [`Buckets::select`]): no window reads them.
    pub(crate) fn words(&self, lo: u64, hi: u64) -> (&[u64], u64) {
        let word = |global: u64| ((global.max(self.base) - self.base).div_ceil(64) as usize).min(self.bits.len());
        let (first, last) = (word(lo - lo % 64), word(hi));
        (&self.bits[first.min(last)..last], self.base + 64 * first.min(last) as u64)
    }
}

impl Buckets {
    /// Buckets for `patches` patches, in the (emptied) bucket memory of a dropped log if any.
    fn new(patches: usize, mut events: Vec<Vec<Event>>, mut bits: Vec<u64>) -> Self {
        bits.clear();
        events.resize_with(patches, Vec::new);
        Buckets {
            events,
            entered: vec![0; patches],
            newest: vec![i64::MIN; patches],
            middle: vec![i64::MIN; patches],
            dropped: vec![0; patches],
            selected: Selected::new(patches, bits),
            tracking: false,
            wanted: AtomicBool::new(false),
            held: 0,
        }
    }

    /// The pending tick's selection of `patch`, whose window starts at `since`: its entered
    /// events from its kept start on, or found by stepping back.
    #[inline]
    pub(crate) fn pending(&self, patch: usize, since: i64) -> &[Event] {
        if !self.tracking {
            return self.between(patch, since, None);
        }
        let start = (self.selected.starts[patch] - self.dropped[patch]) as usize;
        &self.events[patch][start..self.entered[patch]]
    }

    /// The pending tick's selection as bits over global indices `[lo, hi)` if they are kept
    /// (see [`Selected::words`]).
    pub(crate) fn selected_words(&self, lo: u64, hi: u64) -> Option<(&[u64], u64)> {
        self.tracking.then(|| self.selected.words(lo, hi))
    }

    /// Someone read a selection of these buckets whose bits were not kept: keep them from the
    /// next tick on.
    pub(crate) fn want_bits(&self) {
        if !self.tracking {
            self.wanted.store(true, Ordering::Relaxed);
        }
    }

    /// An event of `patch` at `t` (global index `global`) enters: it lies before the tick
    /// `T_k` being computed, and at or after `T_{k-1}`, so every window start of tick k (at
    /// most `T_k - (T_k - T_{k-1})`) has it selected.
    #[inline]
    fn enter(&mut self, patch: usize, t: i64, global: u64) {
        self.entered[patch] += 1;
        self.newest[patch] = t;
        if self.tracking {
            // The first selected event, unless the patch's window was empty until now.
            self.selected.first[patch] = self.selected.first[patch].min(t);
            self.selected.set(global);
        }
    }

    /// Moves each patch's window start to `t_end - lookback[patch]` (tick `t_end`, after its
    /// events entered), flipping the bits of the events that join or leave the selection; or,
    /// if the bits are wanted and not kept yet, starts keeping them with this tick's selection
    /// (`floor`: a global index no later tick selects anything below, a multiple of 64;
    /// `total`: the events appended so far).
    /// (`unread_before`: the bits of events older than this are read by no window again, so
    /// a run leaving whole below it moves its start without reading its events.)
    pub(crate) fn select(
        &mut self,
        t_end: i64,
        lookback: &[i64],
        unread_before: i64,
        floor: impl FnOnce() -> (u64, u64),
    ) {
        if !self.tracking {
            if self.wanted.load(Ordering::Relaxed) {
                self.start_tracking(t_end, lookback, floor());
            }
            return;
        }
        let Buckets { events, entered, dropped, newest, selected, .. } = self;
        for (patch, &lookback) in lookback.iter().enumerate() {
            let since = t_end - lookback;
            if selected.first[patch] >= since && selected.before[patch] < since {
                continue;
            }
            let newest = newest[patch];
            if newest < since && newest < unread_before {
                // Every entered event leaves, and their bits are never read again: the start
                // goes past them from the dense arrays alone (at short windows on a large grid
                // most runs leave whole, and reading each leaving event was a cache miss).
                let entered = entered[patch];
                selected.starts[patch] = dropped[patch] + entered as u64;
                selected.first[patch] = i64::MAX;
                selected.before[patch] = if entered > 0 { newest } else { i64::MIN };
                continue;
            }
            let events = &events[patch][..entered[patch]];
            let mut start = (selected.starts[patch] - dropped[patch]) as usize;
            while start < events.len() && events[start].t < since {
                selected.clear(events[start].global);
                start += 1;
            }
            while start > 0 && events[start - 1].t >= since {
                start -= 1;
                selected.set(events[start].global);
            }
            selected.place(patch, events, dropped[patch], start);
        }
    }

    /// Starts keeping the selection with tick `t_end`'s: each patch's run found by stepping
    /// back, and its bits set.
    fn start_tracking(&mut self, t_end: i64, lookback: &[i64], (floor, total): (u64, u64)) {
        let Buckets { events, entered, dropped, selected, .. } = self;
        selected.bits.clear();
        selected.base = floor;
        selected.cover(total);
        for (patch, &lookback) in lookback.iter().enumerate() {
            let since = t_end - lookback;
            let events = &events[patch][..entered[patch]];
            let start = events.len() - events.iter().rev().take_while(|event| event.t >= since).count();
            events[start..].iter().for_each(|event| selected.set(event.global));
            selected.place(patch, events, dropped[patch], start);
        }
        self.tracking = true;
    }

    /// Patch `patch`'s selection for a window starting at `since`: its entered events with
    /// `t >= since`, found by stepping back from the newest. `end` is where the window's
    /// entered events end (see `Buckets::ends`); `None` for the pending tick's, all entered.
    /// (A galloping search reads fewer timestamps but measured slower: the caller reads the
    /// run next, and this sequential walk has already brought it into cache.)
    #[inline]
    pub fn between(&self, patch: usize, since: i64, end: Option<u64>) -> &[Event] {
        if self.newest[patch] < since {
            return &[];
        }
        let entered = self.entered_part(patch, end);
        let selected = entered.iter().rev().take_while(|event| event.t >= since).count();
        &entered[entered.len() - selected..]
    }

    /// The newest `count` of a patch's events before `end` (a run [`Buckets::between`]
    /// measured).
    #[inline]
    pub(crate) fn newest_of(&self, patch: usize, end: Option<u64>, count: usize) -> &[Event] {
        let entered = self.entered_part(patch, end);
        &entered[entered.len() - count..]
    }

    #[inline]
    fn entered_part(&self, patch: usize, end: Option<u64>) -> &[Event] {
        let end = end.map_or(self.entered[patch], |end| (end - self.dropped[patch]) as usize);
        &self.events[patch][..end]
    }

    /// Where each patch's entered events end now, counted from the patch's first event ever
    /// (trims do not move it): a window read after later ticks entered more finds its own
    /// events' end there, without searching for it.
    pub(crate) fn ends(&self, out: &mut Vec<u64>) {
        out.extend(self.dropped.iter().zip(&self.entered).map(|(&dropped, &entered)| dropped + entered as u64));
    }

    /// Forgets a patch's events before `keep_from` once they are at least half of its bucket,
    /// so the memmove is paid at most once per event; a bucket that grew in a burst gives back
    /// most of its memory once the burst is over.
    fn trim(&mut self, patch: usize, keep_from: i64) {
        // Nothing entered, nothing dead (every event before `keep_from` is entered): an
        // emptied bucket is skipped without touching it.
        if keep_from <= self.middle[patch] || self.entered[patch] == 0 {
            return;
        }
        let (events, entered) = (&mut self.events[patch], &mut self.entered[patch]);
        let dead = if self.newest[patch] < keep_from && 2 * *entered >= events.len() {
            // Every entered event is dead, and they are at least half: known from the dense
            // arrays, without reading the bucket's middle event. At short `dt_max` on a large
            // grid most buckets hold an event now and then, each dead by the next visit, and
            // that cold load was a third of the trims' time (1280 x 720, 100 us windows).
            *entered
        } else {
            // O(1) when less than half is dead, which is most calls. (A middle event before
            // `keep_from` is entered: `keep_from` is at most the `T_k` of the tick just emitted.)
            match events.get(events.len() / 2) {
                Some(middle) if middle.t < keep_from => {}
                Some(middle) => {
                    self.middle[patch] = middle.t;
                    return;
                }
                None => return,
            }
            events[..*entered].partition_point(|event| event.t < keep_from)
        };
        if self.tracking {
            self.selected.forget(patch, &events[..*entered], self.dropped[patch], dead);
        }
        events.drain(..dead);
        // The events left are all at or after `keep_from`.
        self.middle[patch] = events.get(events.len() / 2).map_or(i64::MIN, |event| event.t);
        *entered -= dead;
        self.dropped[patch] += dead as u64;
        self.held -= dead as u64;
        // Wide hysteresis: a bucket whose size swings between a few and a few dozen events
        // (most, at 1280 x 720) would otherwise shrink and regrow, a realloc each way.
        if events.capacity() > 4 * events.len() + 4 * FIRST_ROOM {
            events.shrink_to(2 * events.len() + FIRST_ROOM);
        }
    }
}

/// Events a bucket gets room for when it first receives any.
const FIRST_ROOM: usize = 16;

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
    /// The next bucket the round-robin trim visits.
    sweep: usize,
    /// Scratch of [`EventLog::append`], kept between calls: a chunk's events grouped by patch,
    /// and per patch a count, then a cursor.
    grouped: Vec<Event>,
    cursor: Vec<u32>,
}

impl EventLog {
    /// A log that only feeds the clock's counts (`retrieval = false`) or also the windows.
    pub fn with_retrieval(patches: usize, retrieval: bool) -> Self {
        Self::in_storage(patches, retrieval, SPARE.take().unwrap_or_default())
    }

    fn in_storage(patches: usize, retrieval: bool, storage: Storage) -> Self {
        let Storage { t, patch, buckets, grouped, bits } = storage;
        EventLog {
            retrieval,
            t,
            patch,
            offset: 0,
            start: 0,
            shared: Arc::new(Shared::new(Buckets::new(patches, buckets, bits))),
            sweep: 0,
            grouped,
            cursor: vec![0; patches],
        }
    }

    pub fn buckets(&self) -> RwLockReadGuard<'_, Buckets> {
        self.shared.read()
    }

    pub(crate) fn shared(&self) -> &Arc<Shared> {
        &self.shared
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

    /// Appends a checked chunk in stream order.
    pub fn append(&mut self, events: &impl EventSource, grid: &Grid) {
        let first = self.t.len();
        let patches = grid.patches();
        // Small chunk: straight into the buckets. Large chunk: a counting sort by patch into
        // scratch, then one copy per patch. Writing each event to its own bucket's tail would
        // make every event wait for a load of that bucket's header, out of cache on a large
        // grid; here the per-event work hits the small count array only.
        let sort = self.retrieval && events.len() >= patches / 4;
        self.t.reserve(events.len());
        self.patch.reserve(events.len());
        let cursor = &mut self.cursor;
        events.for_each(|x, y, t, _| {
            let patch = grid.patch_of(x, y);
            self.t.push(t);
            self.patch.push(patch);
            if sort {
                cursor[patch as usize] += 1;
            }
        });
        if !self.retrieval {
            return;
        }
        let global = self.offset + first as u64;
        let event = |i: usize, x, y, t, p: u8| Event { t, global: global + i as u64, x, y, p: u8::from(p > 0) };
        let mut shared = self.shared.write();
        shared.held += events.len() as u64;
        if shared.tracking {
            shared.selected.cover(global + events.len() as u64);
        }
        let patches = &self.patch[first..];
        let buckets = &mut shared.events;
        let mut i = 0;
        if !sort {
            events.for_each(|x, y, t, p| {
                buckets[patches[i] as usize].push(event(i, x, y, t, p));
                i += 1;
            });
            return;
        }
        let mut running = 0;
        for slot in cursor.iter_mut() {
            let count = *slot;
            *slot = running;
            running += count;
        }
        self.grouped.clear();
        self.grouped.resize(patches.len(), Event::default());
        let grouped = &mut self.grouped;
        events.for_each(|x, y, t, p| {
            let slot = &mut cursor[patches[i] as usize];
            grouped[*slot as usize] = event(i, x, y, t, p);
            *slot += 1;
            i += 1;
        });
        // cursor[p] is now the end of patch p's group, and the start of patch p + 1's.
        let mut start = 0;
        for (bucket, end) in buckets.iter_mut().zip(cursor.iter_mut()) {
            let stop = *end as usize;
            if stop > start {
                if bucket.capacity() == 0 {
                    // Room for a few chunks at once: growing 4, 8, 16, ... from empty costs a
                    // realloc per doubling, for tens of thousands of buckets.
                    bucket.reserve(FIRST_ROOM.max(2 * (stop - start)));
                }
                bucket.extend_from_slice(&self.grouped[start..stop]);
            }
            start = stop;
            *end = 0;
        }
    }

    /// Positions in the stream-ordered log of the events from global index `from` on whose
    /// timestamp is below `limit`.
    fn run_below(&self, from: u64, limit: i64) -> std::ops::Range<usize> {
        let first = (from - self.offset) as usize;
        first..first + self.t[first..].iter().take_while(|&&t| t < limit).count()
    }

    /// Walks the events from global index `from` on while their timestamp is below `limit`,
    /// calling `visit(patch)`; returns the index of the first event not visited.
    #[inline]
    pub fn scan_below(&self, from: u64, limit: i64, mut visit: impl FnMut(u32)) -> u64 {
        let run = self.run_below(from, limit);
        self.patch[run.clone()].iter().for_each(|&patch| visit(patch));
        from + run.len() as u64
    }

    /// [`EventLog::scan_below`] that also moves each visited event into its bucket's entered
    /// part: the events before `limit` become selectable.
    pub fn enter_below(&mut self, from: u64, limit: i64, mut visit: impl FnMut(u32)) -> u64 {
        let run = self.run_below(from, limit);
        if !self.retrieval {
            self.patch[run.clone()].iter().for_each(|&patch| visit(patch));
            return from + run.len() as u64;
        }
        let mut buckets = self.shared.write();
        for ((&patch, &t), global) in self.patch[run.clone()].iter().zip(&self.t[run.clone()]).zip(from..) {
            buckets.enter(patch as usize, t, global);
            visit(patch);
        }
        from + run.len() as u64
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
            self.shared.write().select(t_end, lookback, unread_before, floor);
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

    /// Global index of the first held event with `t >= value` (`total` if none).
    pub fn lower_bound(&self, value: i64) -> u64 {
        self.offset + (self.start + self.t[self.start..].partition_point(|&t| t < value)) as u64
    }

    /// Forgets the events before global index `keep` in stream order, and before time
    /// `keep_from` in a share of the buckets: all of them on grids up to 1024 patches, else
    /// round robin, every bucket once per 8 calls (a check is O(1) but touches the bucket).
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
        let share = self.cursor.len().div_ceil(8).max(self.cursor.len().min(1024));
        let mut buckets = self.shared.write();
        if buckets.tracking {
            buckets.selected.forget_before(keep);
        }
        for _ in 0..share {
            buckets.trim(self.sweep, keep_from);
            self.sweep = (self.sweep + 1) % self.cursor.len();
        }
    }
}

/// The memory of a dropped [`EventLog`], emptied: the next log fills warm pages, and its
/// buckets start with the capacities the last recording's patches grew to.
#[derive(Default)]
struct Storage {
    t: Vec<i64>,
    patch: Vec<u32>,
    buckets: Vec<Vec<Event>>,
    grouped: Vec<Event>,
    bits: Vec<u64>,
}

static SPARE: Spare<Storage> = Spare::new();

impl Storage {
    fn bytes(&self) -> usize {
        use std::mem::size_of;
        let events = self.buckets.iter().map(Vec::capacity).sum::<usize>() + self.grouped.capacity();
        let headers = self.buckets.capacity() * size_of::<Vec<Event>>();
        self.t.capacity() * 8
            + self.patch.capacity() * 4
            + events * size_of::<Event>()
            + headers
            + self.bits.capacity() * 8
    }
}

impl Drop for EventLog {
    fn drop(&mut self) {
        // Windows still reading the buckets copy their events out first.
        self.shared.release(i64::MAX, u64::MAX);
        let storage = self.take_storage();
        let bytes = storage.bytes();
        SPARE.give(storage, bytes);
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
            grouped: std::mem::take(&mut self.grouped),
            bits: std::mem::take(&mut buckets.selected.bits),
        };
        drop(buckets);
        storage.t.clear();
        storage.patch.clear();
        storage.buckets.iter_mut().for_each(Vec::clear);
        storage
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
        log.append(&EventsView::from_slices(&x, &y, &t, &p), &grid);
        assert_eq!((log.total(), log.held()), (n as u64, n as u64));
        let mut seen = 0;
        assert_eq!(log.enter_below(0, 20, |_| seen += 1), 20);
        assert_eq!(seen, 20);
        assert_eq!(log.buckets().entered[1], 10);
        // Events 13, 15, 17, 19 of patch 1 have t >= 12 and t < 20.
        let run: Vec<u64> = log.buckets().between(1, 12, None).iter().map(|event| event.global).collect();
        assert_eq!(run, vec![13, 15, 17, 19]);
        assert_eq!(log.lower_bound(4_000), 4_000);
        assert_eq!(log.lower_bound(i64::MAX), n as u64);
        assert_eq!(log.scan_below(5, 20, |_| {}), 20);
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
            log.append(&events, &grid);
            log.enter_below(0, 4_000, |_| {});
        };
        let mut used = EventLog::with_retrieval(grid.patches(), true);
        fill(&mut used);
        let storage = used.take_storage();
        assert!(storage.bytes() >= n * (12 + std::mem::size_of::<Event>()));
        // A grid of another size: buckets are added or dropped to fit.
        for patches in [grid.patches(), 3, grid.patches() + 5] {
            let storage = Storage { buckets: storage.buckets.clone(), ..Storage::default() };
            let recycled = EventLog::in_storage(patches, true, storage);
            assert_eq!((recycled.total(), recycled.held(), recycled.buckets().events.len()), (0, 0, patches));
            assert!((0..patches).all(|patch| recycled.buckets().between(patch, i64::MIN, None).is_empty()));
        }
        let mut recycled = EventLog::in_storage(grid.patches(), true, storage);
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

    #[test]
    fn dropping_keeps_what_later_ticks_read() {
        let grid = Grid::new(&Config::new(8, 4).unwrap());
        let mut log = EventLog::with_retrieval(grid.patches(), true);
        let n = 10_000;
        let (x, y, p) = (vec![1u16; n], vec![0u16; n], vec![0u8; n]);
        let t: Vec<i64> = (0..n as i64).collect();
        log.append(&EventsView::from_slices(&x, &y, &t, &p), &grid);
        log.enter_below(0, 9_000, |_| {});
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
