//! The patch-ordered side of the event buffer: one bucket of 24-byte events per patch, in
//! time order, so that a window's selection of a patch is one contiguous run at the bucket's
//! tail. The pending tick's runs are kept from tick to tick (each patch's window start, moved
//! over just the events that join or leave, and one bit per event for the ascending indices;
//! see [`Selected`]); a window read after later ticks finds its runs by stepping back over
//! just its selected events (SPEC.md section 8: O(patches + selected), never a rescan of the
//! longest lookback).

use std::sync::atomic::{AtomicBool, Ordering};

/// Events a bucket gets room for when it first receives any.
pub(super) const FIRST_ROOM: usize = 16;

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
    pub(super) events: Vec<Vec<Event>>,
    pub(super) entered: Vec<usize>,
    /// Per patch, the timestamp of its newest entered event (`i64::MIN` before the first): a
    /// patch with nothing since a window's start is answered from this dense array, without a
    /// cache miss into its bucket (most patches, at fine ticks on a large grid).
    pub(super) newest: Vec<i64>,
    /// Per patch, the events trimmed from its bucket's front so far.
    pub(super) dropped: Vec<u64>,
    /// Per patch, the timestamp of its bucket's middle event when last looked at: the bucket
    /// cannot be half dead before the trims' limit passes it (appends only move the middle
    /// to later events), so most trim checks read this dense array and not the bucket.
    pub(super) middle: Vec<i64>,
    /// The pending tick's selection, kept up to date from tick to tick once `tracking` (see
    /// [`Selected`]); before, a tick's runs are found by stepping back from each patch's
    /// newest. Tracking costs about a third of a tick's work and pays for itself only when
    /// the windows' indices (or records, or sizes) are read, so it starts at the first tick
    /// after one of those was `wanted`, and never for a log whose windows are only rendered.
    pub(super) selected: Selected,
    pub(super) tracking: bool,
    pub(super) wanted: AtomicBool,
    /// Events in all buckets together.
    pub(super) held: u64,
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
    pub(super) starts: Vec<u64>,
    /// Per patch, the timestamp of the event at its start (`i64::MAX` if none is entered),
    /// and of the one before it (`i64::MIN` if none is held): the start stays while the new
    /// window start lies in between, which is checked from these two dense arrays alone.
    pub(super) first: Vec<i64>,
    pub(super) before: Vec<i64>,
    pub(super) bits: Bits,
}

/// One bit per held event in stream order: bit `g - base` is set iff the event of global
/// index `g` is selected (`base` is a multiple of 64; the bits of events before it are gone,
/// none of them can be selected).
#[derive(Debug, Clone, Default)]
pub(crate) struct Bits {
    pub(super) words: Vec<u64>,
    pub(super) base: u64,
}

impl Bits {
    #[inline]
    pub(super) fn set(&mut self, global: u64) {
        let bit = global - self.base;
        self.words[(bit / 64) as usize] |= 1 << (bit % 64);
    }

    /// Clears an event's bit; the bits before `base` are gone already.
    #[inline]
    pub(super) fn clear(&mut self, global: u64) {
        if let Some(bit) = global.checked_sub(self.base) {
            self.words[(bit / 64) as usize] &= !(1 << (bit % 64));
        }
    }

    /// Sets or clears a bit as a [`Band`] asked: `flip = global << 1 | set`.
    #[inline]
    pub(super) fn apply(&mut self, flip: u64) {
        match flip & 1 {
            1 => self.set(flip >> 1),
            _ => self.clear(flip >> 1),
        }
    }

    /// Sets the bits of global indices `[lo, hi)` (all held).
    pub(super) fn set_range(&mut self, lo: u64, hi: u64) {
        let (lo, hi) = (lo - self.base, hi - self.base);
        if lo >= hi {
            return;
        }
        let (first, last) = ((lo / 64) as usize, ((hi - 1) / 64) as usize);
        let low_mask = u64::MAX << (lo % 64);
        let high_mask = u64::MAX >> (63 - (hi - 1) % 64);
        if first == last {
            self.words[first] |= low_mask & high_mask;
            return;
        }
        self.words[first] |= low_mask;
        self.words[first + 1..last].fill(u64::MAX);
        self.words[last] |= high_mask;
    }

    /// Room for the bits of the events before global index `total`.
    pub(super) fn cover(&mut self, total: u64) {
        let words = (total - self.base).div_ceil(64) as usize;
        if words > self.words.len() {
            self.words.resize(words, 0);
        }
    }

    /// Forgets the bits of the events before global index `keep` (none of which a future
    /// tick selects) once they are the larger half: amortized O(1) per event, as the log.
    pub(super) fn forget_before(&mut self, keep: u64) {
        let dead = ((keep.saturating_sub(self.base) / 64) as usize).min(self.words.len());
        if dead > 64 && 2 * dead > self.words.len() {
            self.words.drain(..dead);
            self.base += 64 * dead as u64;
        }
    }

    /// The words holding the bits of global indices `[lo, hi)`, and the global index of the
    /// first word's bit 0. Bits outside the range but in those words are clear: no event there
    /// is selected (and a clock-only log, which selects nothing, has no bits at all). Bits
    /// below the first word may be stale (see [`Buckets::select`]): no window reads them.
    pub(crate) fn words(&self, lo: u64, hi: u64) -> (&[u64], u64) {
        let word = |global: u64| ((global.max(self.base) - self.base).div_ceil(64) as usize).min(self.words.len());
        let (first, last) = (word(lo - lo % 64), word(hi));
        (&self.words[first.min(last)..last], self.base + 64 * first.min(last) as u64)
    }
}

impl Selected {
    pub(super) fn new(patches: usize, words: Vec<u64>) -> Self {
        Selected {
            starts: vec![0; patches],
            first: vec![i64::MAX; patches],
            before: vec![i64::MIN; patches],
            bits: Bits { words, base: 0 },
        }
    }
}

/// How many walks ahead [`Band::select`] fetches a window start's bucket.
const WALKS_AHEAD: usize = 16;

/// The per-patch state of the patches `first..first + len` (a band of the grid), borrowed
/// from [`Buckets`] so that bands can be worked on by several threads at once. A band never
/// touches the bits itself: it hands each bit to change to `flip` (`global << 1 | set`),
/// written at once on one thread, collected and written after the bands on several.
pub(super) struct Band<'a> {
    pub(super) first: usize,
    events: &'a mut [Vec<Event>],
    entered: &'a mut [usize],
    newest: &'a mut [i64],
    dropped: &'a mut [u64],
    middle: &'a mut [i64],
    starts: &'a mut [u64],
    start_t: &'a mut [i64],
    before: &'a mut [i64],
}

impl<'a> Band<'a> {
    pub(super) fn len(&self) -> usize {
        self.entered.len()
    }

    /// The band's first `len` patches, and the rest.
    fn split_at(self, len: usize) -> (Band<'a>, Band<'a>) {
        let Band { first, events, entered, newest, dropped, middle, starts, start_t, before } = self;
        let (events, events_rest) = events.split_at_mut(len);
        let (entered, entered_rest) = entered.split_at_mut(len);
        let (newest, newest_rest) = newest.split_at_mut(len);
        let (dropped, dropped_rest) = dropped.split_at_mut(len);
        let (middle, middle_rest) = middle.split_at_mut(len);
        let (starts, starts_rest) = starts.split_at_mut(len);
        let (start_t, start_t_rest) = start_t.split_at_mut(len);
        let (before, before_rest) = before.split_at_mut(len);
        (
            Band { first, events, entered, newest, dropped, middle, starts, start_t, before },
            Band {
                first: first + len,
                events: events_rest,
                entered: entered_rest,
                newest: newest_rest,
                dropped: dropped_rest,
                middle: middle_rest,
                starts: starts_rest,
                start_t: start_t_rest,
                before: before_rest,
            },
        )
    }

    /// The band's patches, as a range of the grid's.
    pub(super) fn patches(&self) -> std::ops::Range<usize> {
        self.first..self.first + self.len()
    }

    /// Appends events to the band's local patch `patch`'s bucket.
    #[inline]
    pub(super) fn bucket(&mut self, patch: usize) -> &mut Vec<Event> {
        &mut self.events[patch]
    }

    /// An event of local patch `patch` at `t` enters: it lies before the tick `T_k` being
    /// computed, and at or after `T_{k-1}`, so every window start of tick k (at most
    /// `T_k - (T_k - T_{k-1})`) has it selected (its bit is set by the caller).
    #[inline]
    pub(super) fn enter(&mut self, patch: usize, t: i64, tracking: bool) {
        self.entered[patch] += 1;
        self.newest[patch] = t;
        if tracking {
            // The first selected event, unless the patch's window was empty until now.
            self.start_t[patch] = self.start_t[patch].min(t);
        }
    }

    /// [`Band::enter`] of the next `count` events of local patch `patch`, the last at `last`.
    #[inline]
    pub(super) fn enter_run(&mut self, patch: usize, count: usize, last: i64, tracking: bool) {
        let first = self.entered[patch];
        self.entered[patch] += count;
        self.newest[patch] = last;
        // A window start's event is entered, so older than any entering: only an empty
        // window's start moves, to the first of them.
        if tracking && self.start_t[patch] == i64::MAX {
            self.start_t[patch] = self.events[patch][first].t;
        }
    }

    /// Puts a patch's window start at position `start` of its entered events, with the
    /// timestamps at and before it.
    #[inline]
    fn place(&mut self, patch: usize, start: usize) {
        let events = &self.events[patch][..self.entered[patch]];
        self.starts[patch] = self.dropped[patch] + start as u64;
        self.start_t[patch] = events.get(start).map_or(i64::MAX, |event| event.t);
        self.before[patch] = if start > 0 { events[start - 1].t } else { i64::MIN };
    }

    /// Moves each of the band's patches' window start to `t_end - lookback[patch]` (tick
    /// `t_end`, after its events entered; `lookback`: the band's part of the grid), flipping
    /// the bits of the events that join or leave the selection. `unread_before`: the bits of
    /// events older than this are read by no window again, so a run leaving whole below it
    /// moves its start without reading its events. `moving`: scratch for the patches whose
    /// start walks over their events.
    pub(super) fn select(
        &mut self,
        t_end: i64,
        lookback: &[i64],
        unread_before: i64,
        moving: &mut Vec<u32>,
        flip: &mut impl FnMut(u64),
    ) {
        // First, from the dense arrays alone, the patches whose start walks; then the walks.
        // Each walk begins with a load from a bucket last read a lookback ago, often from
        // memory, so the bucket a few walks ahead is fetched while this one is walked.
        moving.clear();
        for (patch, &lookback) in lookback.iter().enumerate() {
            let since = t_end - lookback;
            if self.start_t[patch] >= since && self.before[patch] < since {
                continue;
            }
            let newest = self.newest[patch];
            if newest < since && newest < unread_before {
                // Every entered event leaves, and their bits are never read again: the start
                // goes past them from the dense arrays alone (at short windows on a large grid
                // most runs leave whole, and reading each leaving event was a cache miss).
                let entered = self.entered[patch];
                self.starts[patch] = self.dropped[patch] + entered as u64;
                self.start_t[patch] = i64::MAX;
                self.before[patch] = if entered > 0 { newest } else { i64::MIN };
                continue;
            }
            moving.push(patch as u32);
        }
        for (next, &patch) in moving.iter().enumerate() {
            if let Some(&ahead) = moving.get(next + WALKS_AHEAD) {
                self.fetch_start(ahead as usize);
            }
            let patch = patch as usize;
            let since = t_end - lookback[patch];
            let events = &self.events[patch][..self.entered[patch]];
            let mut start = (self.starts[patch] - self.dropped[patch]) as usize;
            while start < events.len() && events[start].t < since {
                flip(events[start].global << 1);
                start += 1;
            }
            while start > 0 && events[start - 1].t >= since {
                start -= 1;
                flip(events[start].global << 1 | 1);
            }
            self.place(patch, start);
        }
    }

    /// Starts fetching the event at patch `patch`'s window start into the cache.
    #[inline]
    fn fetch_start(&self, patch: usize) {
        let start = (self.starts[patch] - self.dropped[patch]) as usize;
        let events = &self.events[patch][..self.entered[patch]];
        // The walk reads this event forward, or the one before it backward.
        if let Some(event) = events.get(start).or(events.last()) {
            mem_prefetch::prefetch_read_data::<_, 3>(event);
        }
    }

    /// Starts keeping the band's selection with tick `t_end`'s: each patch's run found by
    /// stepping back, and its bits set.
    fn start_tracking(&mut self, t_end: i64, lookback: &[i64], bits: &mut Bits) {
        for (patch, &lookback) in lookback.iter().enumerate() {
            let since = t_end - lookback;
            let events = &self.events[patch][..self.entered[patch]];
            let start = events.len() - events.iter().rev().take_while(|event| event.t >= since).count();
            events[start..].iter().for_each(|event| bits.set(event.global));
            self.place(patch, start);
        }
    }

    /// Forgets local patch `patch`'s events before `keep_from` once they are at least half of
    /// its bucket, so the memmove is paid at most once per event; a bucket that grew in a
    /// burst gives back most of its memory by the trim after the one dropping the burst.
    /// Returns the events forgotten; `tracking`: the selection is kept, and the bits of
    /// forgotten selected events go to `flip`.
    pub(super) fn trim(&mut self, patch: usize, keep_from: i64, tracking: bool, flip: &mut impl FnMut(u64)) -> u64 {
        // Nothing entered, nothing dead (every event before `keep_from` is entered): an
        // emptied bucket is skipped without touching it.
        if keep_from <= self.middle[patch] || self.entered[patch] == 0 {
            return 0;
        }
        let (events, entered) = (&mut self.events[patch], &mut self.entered[patch]);
        let dead = if self.newest[patch] < keep_from && 2 * *entered >= events.len() {
            // Every entered event is dead, and they are at least half: known from the dense
            // arrays, without reading the bucket's middle event: at short `dt_max` on a large
            // grid most buckets hold an event now and then, each dead by the next visit, and
            // that cold load would dominate the trim.
            *entered
        } else {
            // O(1) when less than half is dead, which is most calls. (A middle event before
            // `keep_from` is entered: `keep_from` is at most the `T_k` of the tick just emitted.)
            let middle = events.len() / 2;
            let middle_t = match events.get(middle) {
                Some(event) if event.t < keep_from => event.t,
                Some(event) => {
                    self.middle[patch] = event.t;
                    return 0;
                }
                None => return 0,
            };
            // Past the middle, which is dead, and up to the newest entered event.
            let guess = guess_position(middle, *entered, (middle_t, self.newest[patch]), keep_from);
            first_from(&events[..*entered], guess, keep_from)
        };
        if tracking {
            // The first `dead` entered events are about to go, none of them selected by a
            // later tick: the start moves past those still selected now, and nothing before
            // it is held any more.
            let start = (self.starts[patch] - self.dropped[patch]) as usize;
            if start < dead {
                events[start..dead].iter().for_each(|event| flip(event.global << 1));
                self.starts[patch] = self.dropped[patch] + dead as u64;
                self.start_t[patch] = events[..*entered].get(dead).map_or(i64::MAX, |event| event.t);
            }
            if start <= dead {
                self.before[patch] = i64::MIN;
            }
        }
        events.drain(..dead);
        // The events left are all at or after `keep_from`.
        self.middle[patch] = events.get(events.len() / 2).map_or(i64::MIN, |event| event.t);
        *entered -= dead;
        self.dropped[patch] += dead as u64;
        // Wide hysteresis, sized by what the bucket held before this trim: it fills to about
        // that again by its next trim (a steady patch swings between its live events and those
        // plus a sweep's worth), so sizing by what is left would shrink and regrow it, a
        // realloc each way, every sweep. A burst's room goes at the next trim; an emptied
        // bucket, which no trim visits again until it fills, gives it back now.
        let held = if events.is_empty() { 0 } else { events.len() + dead };
        if events.capacity() > 4 * held + 4 * FIRST_ROOM {
            events.shrink_to(2 * held + FIRST_ROOM);
        }
        dead as u64
    }
}

/// Where the first event at or after `t` likely lies among positions `lo..hi` of a bucket whose
/// events there run from time `t_lo` to `t_hi`: in proportion, as a steady patch fills its
/// bucket evenly in time.
fn guess_position(lo: usize, hi: usize, (t_lo, t_hi): (i64, i64), t: i64) -> usize {
    if t_hi <= t_lo || hi <= lo {
        return lo;
    }
    let share = (i128::from(t) - i128::from(t_lo)).clamp(0, i128::from(t_hi) - i128::from(t_lo));
    lo + (share * (hi - lo) as i128 / (i128::from(t_hi) - i128::from(t_lo))) as usize
}

/// The first position of `events` (in time order) at or after `t`, sought from `guess`: in
/// strides doubling away from it until they pass `t`, then by halving within the last
/// stride. A good guess costs a few nearby loads, where a search of the whole bucket misses the
/// cache at each halving.
fn first_from(events: &[Event], guess: usize, t: i64) -> usize {
    let before = |i: usize| events[i].t < t;
    let guess = guess.min(events.len());
    let (lo, hi) = if guess < events.len() && before(guess) {
        // The answer lies past `guess`.
        let (mut lo, mut step) = (guess, 1);
        loop {
            let next = lo + step;
            if next >= events.len() || !before(next) {
                break (lo + 1, next.min(events.len()));
            }
            (lo, step) = (next, 2 * step);
        }
    } else {
        // The answer lies at or before `guess`.
        let (mut hi, mut step) = (guess, 1);
        loop {
            if hi < step {
                break (0, hi);
            }
            let next = hi - step;
            if before(next) {
                break (next + 1, hi);
            }
            (hi, step) = (next, 2 * step);
        }
    };
    lo + events[lo..hi].partition_point(|event| event.t < t)
}

impl Buckets {
    /// Buckets for `patches` patches, in the (emptied) bucket memory of a dropped log if any.
    pub(super) fn new(patches: usize, mut events: Vec<Vec<Event>>, mut bits: Vec<u64>) -> Self {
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

    /// No buckets, for a log that only feeds the clock (it never reads them): the dense
    /// per-patch arrays are left empty, and a dropped log's bucket memory is kept as it was,
    /// to hand on to the next log with buckets.
    pub(super) fn none(events: Vec<Vec<Event>>, mut bits: Vec<u64>) -> Self {
        bits.clear();
        Buckets {
            events,
            selected: Selected { bits: Bits { words: bits, base: 0 }, ..Selected::default() },
            ..Buckets::default()
        }
    }

    /// Every patch as one band, and the bits.
    pub(super) fn whole(&mut self) -> (Band<'_>, &mut Bits) {
        let Buckets { events, entered, newest, dropped, middle, selected, .. } = self;
        let Selected { starts, first, before, bits } = selected;
        let band = Band { first: 0, events, entered, newest, dropped, middle, starts, start_t: first, before };
        (band, bits)
    }

    /// The patches split into bands at `bounds` (ascending patch indices from 0 to the
    /// number of patches), and the bits.
    pub(super) fn bands(&mut self, bounds: &[usize]) -> (Vec<Band<'_>>, &mut Bits) {
        let (mut rest, bits) = self.whole();
        let mut bands = Vec::with_capacity(bounds.len());
        for pair in bounds.windows(2) {
            let (band, after) = rest.split_at(pair[1] - pair[0]);
            bands.push(band);
            rest = after;
        }
        (bands, bits)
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
    /// (see [`Bits::words`]).
    pub(crate) fn selected_words(&self, lo: u64, hi: u64) -> Option<(&[u64], u64)> {
        self.tracking.then(|| self.selected.bits.words(lo, hi))
    }

    /// Someone read a selection of these buckets whose bits were not kept: keep them from the
    /// next tick on.
    pub(crate) fn want_bits(&self) {
        if !self.tracking {
            self.wanted.store(true, Ordering::Relaxed);
        }
    }

    /// Whether the bits are not kept yet but wanted: the next [`Buckets::select`] starts them.
    pub(super) fn starts_tracking(&self) -> bool {
        !self.tracking && self.wanted.load(Ordering::Relaxed)
    }

    /// Starts keeping the selection with tick `t_end`'s: each patch's run found by stepping
    /// back, and its bits set (`floor`: a global index no later tick selects anything below, a
    /// multiple of 64; `total`: the events appended so far).
    pub(super) fn start_tracking(&mut self, t_end: i64, lookback: &[i64], (floor, total): (u64, u64)) {
        let (mut band, bits) = self.whole();
        bits.words.clear();
        bits.base = floor;
        bits.cover(total);
        band.start_tracking(t_end, lookback, bits);
        self.tracking = true;
    }

    /// Patch `patch`'s selection for a window starting at `since`: its entered events with
    /// `t >= since`, found by stepping back from the newest. `end` is where the window's
    /// entered events end (see `Buckets::ends`); `None` for the pending tick's, all entered.
    /// (A sequential walk rather than a galloping search: the caller reads the run next, and
    /// the walk has already brought it into cache.)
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
    pub(super) fn entered_part(&self, patch: usize, end: Option<u64>) -> &[Event] {
        let end = end.map_or(self.entered[patch], |end| (end - self.dropped[patch]) as usize);
        &self.events[patch][..end]
    }

    /// Where each patch's entered events end now, counted from the patch's first event ever
    /// (trims do not move it): a window read after later ticks entered more finds its own
    /// events' end there, without searching for it.
    pub(crate) fn ends(&self, out: &mut Vec<u64>) {
        out.extend(self.dropped.iter().zip(&self.entered).map(|(&dropped, &entered)| dropped + entered as u64));
    }
}

#[cfg(test)]
mod tests {
    use super::{Buckets, Event, FIRST_ROOM};

    /// Appends events at `times` to the one patch's bucket, enters them, and trims it before
    /// `keep_from`: the events dropped, then the bucket's length and capacity.
    fn trimmed(buckets: &mut Buckets, times: impl IntoIterator<Item = i64>, keep_from: i64) -> (u64, usize, usize) {
        let (mut band, _) = buckets.whole();
        for t in times {
            band.bucket(0).push(Event { t, ..Event::default() });
            band.enter(0, t, false);
        }
        let dead = band.trim(0, keep_from, false, &mut |_| panic!("nothing is tracked"));
        (dead, band.bucket(0).len(), band.bucket(0).capacity())
    }

    /// Sought from any guess, in or past the bucket, the first event at or after any time is
    /// where a search of the whole bucket finds it: over runs of equal times, gaps, and times
    /// before and after all of them.
    #[test]
    fn the_first_event_from_a_guess_is_the_one_a_search_finds() {
        let mut random = crate::testing::xorshift();
        for len in (0..40).chain([100, 1_000, 4_097]) {
            let mut t = 0;
            let events: Vec<Event> = (0..len)
                .map(|_| {
                    t += [0, 0, 1, 3, 250][(random() % 5) as usize];
                    Event { t, ..Event::default() }
                })
                .collect();
            for _ in 0..200 {
                let at = (random() % (t as u64 + 20)) as i64 - 10;
                let guess = (random() % (len as u64 + 4)) as usize;
                let found = super::first_from(&events, guess, at);
                assert_eq!(found, events.partition_point(|event| event.t < at), "{len} events, from {guess}, t {at}");
            }
        }
        assert_eq!(super::guess_position(10, 20, (100, 200), 150), 15);
        assert_eq!(super::guess_position(10, 20, (100, 200), i64::MAX), 20);
        assert_eq!(super::guess_position(10, 20, (100, 100), 150), 10, "no span to guess by");
        assert_eq!(super::guess_position(0, 1 << 40, (-(1 << 62), 1 << 62), 0), 1 << 39);
    }

    /// A steady patch keeps its room from trim to trim (no shrink and regrow each sweep); a
    /// burst's room goes at the next trim, and an emptied bucket's at once.
    #[test]
    fn trims_keep_a_steady_buckets_room_and_give_back_a_bursts() {
        let mut buckets = Buckets::new(1, Vec::new(), Vec::new());
        // Steady: 300 events, 213 of them dead, then as many again.
        let (dead, live, room) = trimmed(&mut buckets, 0..300, 213);
        assert_eq!((dead, live), (213, 87));
        assert!(room >= 300, "the room of what it held before the trim stays ({room})");
        let (dead, live, again) = trimmed(&mut buckets, 300..513, 426);
        assert_eq!((dead, live, again), (213, 87, room), "refilled in place");
        // A burst of 10,000, then a trickle: the room goes once a trim finds the trickle.
        let (_, live, room) = trimmed(&mut buckets, (513..10_513).chain([20_000]), 20_000);
        assert!(live == 1 && room > 10_000, "kept a trim longer ({room})");
        let (dead, live, room) = trimmed(&mut buckets, [20_001, 20_002, 20_003], 20_003);
        assert_eq!((dead, live), (3, 1));
        assert!(room <= 4 * 4 + 4 * FIRST_ROOM, "given back ({room})");
        // A bucket left empty gives its room back at once.
        let (_, _, room) = trimmed(&mut buckets, 30_000..30_500, 40_000);
        assert!(room <= 4 * FIRST_ROOM, "an emptied bucket keeps little ({room})");
    }
}
