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
    /// Bit `g - base` is set iff the event of global index `g` is selected (`base` is a
    /// multiple of 64; the bits of events before it are gone, none of them can be selected).
    pub(super) bits: Vec<u64>,
    pub(super) base: u64,
}

impl Selected {
    pub(super) fn new(patches: usize, bits: Vec<u64>) -> Self {
        Selected {
            starts: vec![0; patches],
            first: vec![i64::MAX; patches],
            before: vec![i64::MIN; patches],
            bits,
            base: 0,
        }
    }

    #[inline]
    pub(super) fn set(&mut self, global: u64) {
        let bit = global - self.base;
        self.bits[(bit / 64) as usize] |= 1 << (bit % 64);
    }

    /// Clears an event's bit; the bits before `base` are gone already.
    #[inline]
    pub(super) fn clear(&mut self, global: u64) {
        if let Some(bit) = global.checked_sub(self.base) {
            self.bits[(bit / 64) as usize] &= !(1 << (bit % 64));
        }
    }

    /// A patch's first `dead` entered events (of `entered`, counted from `dropped`) are about
    /// to be trimmed, none of them selected by a later tick: its start moves past those still
    /// selected now, and nothing before it is held any more.
    pub(super) fn forget(&mut self, patch: usize, entered: &[Event], dropped: u64, dead: usize) {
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
    pub(super) fn place(&mut self, patch: usize, entered: &[Event], dropped: u64, start: usize) {
        self.starts[patch] = dropped + start as u64;
        self.first[patch] = entered.get(start).map_or(i64::MAX, |event| event.t);
        self.before[patch] = if start > 0 { entered[start - 1].t } else { i64::MIN };
    }

    /// Room for the bits of the events before global index `total`.
    pub(super) fn cover(&mut self, total: u64) {
        let words = (total - self.base).div_ceil(64) as usize;
        if words > self.bits.len() {
            self.bits.resize(words, 0);
        }
    }

    /// Forgets the bits of the events before global index `keep` (none of which a future
    /// tick selects) once they are the larger half: amortized O(1) per event, as the log.
    pub(super) fn forget_before(&mut self, keep: u64) {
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
    pub(super) fn enter(&mut self, patch: usize, t: i64, global: u64) {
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
    pub(super) fn start_tracking(&mut self, t_end: i64, lookback: &[i64], (floor, total): (u64, u64)) {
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

    /// Forgets a patch's events before `keep_from` once they are at least half of its bucket,
    /// so the memmove is paid at most once per event; a bucket that grew in a burst gives back
    /// most of its memory once the burst is over.
    pub(super) fn trim(&mut self, patch: usize, keep_from: i64) {
        // Nothing entered, nothing dead (every event before `keep_from` is entered): an
        // emptied bucket is skipped without touching it.
        if keep_from <= self.middle[patch] || self.entered[patch] == 0 {
            return;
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
