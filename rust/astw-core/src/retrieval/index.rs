//! A whole recording's events grouped by patch, for rendering windows on several threads.
//!
//! The streaming partitioner's buckets change under every tick, so a window rendered on
//! another thread needs its own copy of the selection (24 bytes per selected event, and each
//! event is selected by several windows). When the whole recording is at hand, one immutable
//! copy grouped by patch serves every window instead: a worker finds a patch's selection as a
//! run of its group, with a cursor per patch that moves each run's start and end over the
//! events joining or leaving it across the worker's windows (taken in time order). Windows
//! whose patches all share one lookback are each one time range of the stream, and a worker
//! groups just that range instead ([`RangeGroups`]).

use crate::retrieval::buckets::Event;
use crate::retrieval::select::{Selection, EVENTS};
use crate::{EventSource, Grid};
use std::sync::atomic::{AtomicBool, Ordering};

/// Events grouped by patch (row-major), each group in time order.
#[derive(Debug)]
pub struct PatchIndex {
    events: Vec<Event>,
    /// Patch `p`'s group is `events[group[p]..group[p + 1]]`.
    group: Vec<usize>,
}

impl PatchIndex {
    /// Bytes per patch beside the events: the group's start.
    pub(crate) const BYTES_PER_PATCH: usize = std::mem::size_of::<usize>();

    /// The whole recording of checked `events`, grouped by patch.
    pub fn new(events: &impl EventSource, grid: &Grid) -> Self {
        Self::unless_stopped(events, grid, None).expect("never stopped")
    }

    /// [`PatchIndex::new`], given up (`None`) soon after `stop` is set.
    pub(crate) fn unless_stopped(events: &impl EventSource, grid: &Grid, stop: Option<&AtomicBool>) -> Option<Self> {
        // A recycled buffer when one fits: frames on many recordings in a row, or the same
        // call repeated, then group into warm memory instead of faulting in fresh pages (and
        // without zeroing it first: the grouping writes every slot).
        let mut sorted = EVENTS.take_as_given(events.len());
        let mut group = Vec::new();
        group_by_patch(events, 0..events.len(), grid, &mut group, &mut sorted, stop)
            .then_some(PatchIndex { events: sorted, group })
    }

    pub fn patches(&self) -> usize {
        self.group.len() - 1
    }
}

/// One thread's view of a [`PatchIndex`]: where each patch's run starts and ends
/// (`t_end - L <= t < t_end`) at the last window it selected. Both only move by the events
/// that join or leave a patch's run from one window to the next, not by the events it keeps
/// (each event lies in several windows).
#[derive(Debug, Clone)]
pub struct Cursor {
    ends: Vec<usize>,
    starts: Vec<usize>,
    /// Per patch the timestamps around its end and its start: `t` of `events[end]` and of
    /// `events[start]` (i64::MAX past the group), of `events[end - 1]` and of
    /// `events[start - 1]` (i64::MIN before it). Most patches have nothing new, nothing
    /// leaving and nothing selected in a short window, and these say so without a cache
    /// miss into the index.
    next_t: Vec<i64>,
    last_t: Vec<i64>,
    start_t: Vec<i64>,
    before_t: Vec<i64>,
    t_end: i64,
}

impl Cursor {
    /// Bytes per patch: the run's two ends and the four timestamps around them.
    pub(crate) const BYTES_PER_PATCH: usize = 2 * std::mem::size_of::<usize>() + 4 * std::mem::size_of::<i64>();

    pub fn new(index: &PatchIndex) -> Self {
        Self::at(index, i64::MIN)
    }

    /// A cursor for windows ending at `t_end` or later: each patch's end found by binary
    /// search, its (empty) run starting there.
    pub fn at(index: &PatchIndex, t_end: i64) -> Self {
        let patches = index.patches();
        let (events, group) = (&index.events, &index.group);
        let ends: Vec<usize> =
            (0..patches).map(|p| group[p] + events[group[p]..group[p + 1]].partition_point(|e| e.t < t_end)).collect();
        let next_t: Vec<i64> = (0..patches).map(|p| index.t_at(ends[p], group[p + 1])).collect();
        let last_t: Vec<i64> = (0..patches).map(|p| index.t_before(ends[p], group[p])).collect();
        Cursor { starts: ends.clone(), start_t: next_t.clone(), before_t: last_t.clone(), ends, next_t, last_t, t_end }
    }

    /// The selection of the window ending at `t_end` with `lookback`: per patch the events
    /// with `t_end - L <= t < t_end`. Windows must come in non-decreasing `t_end` (the ends
    /// only move forward); costs O(patches + events joining or leaving since the previous
    /// window).
    #[allow(clippy::needless_range_loop)] // seven arrays indexed by patch
    pub fn select<'a>(&'a mut self, index: &'a PatchIndex, lookback: &'a [i64], t_end: i64) -> Selection<'a> {
        assert!(t_end >= self.t_end, "a cursor takes windows in time order");
        self.t_end = t_end;
        let events = &index.events;
        for patch in 0..self.ends.len() {
            let (first, stop) = (index.group[patch], index.group[patch + 1]);
            if self.next_t[patch] < t_end {
                let end = &mut self.ends[patch];
                while *end < stop && events[*end].t < t_end {
                    *end += 1;
                }
                self.next_t[patch] = index.t_at(*end, stop);
                self.last_t[patch] = events[*end - 1].t;
            }
            // The start moves to the first event at or after `since`, forward over events
            // that left (none at or past the end: they lie at or after t_end > since), or
            // back over events a longer lookback takes again.
            let since = t_end - lookback[patch];
            if self.start_t[patch] < since || self.before_t[patch] >= since {
                let start = &mut self.starts[patch];
                while *start < stop && events[*start].t < since {
                    *start += 1;
                }
                while *start > first && events[*start - 1].t >= since {
                    *start -= 1;
                }
                self.start_t[patch] = index.t_at(*start, stop);
                self.before_t[patch] = index.t_before(*start, first);
            }
        }
        Selection::of_ranges(&self.starts, &self.ends, events, lookback, t_end, (0, events.len() as u64))
    }
}

/// A stable counting sort of checked `events[range]` by patch into `sorted` (resized to the
/// range's length; it need not be zeroed, every slot is written): two passes, no comparisons.
/// Patch `p`'s run is then `sorted[group[p]..group[p + 1]]`, in stream order. Each pass looks
/// the patch up again (two table reads) rather than keeping it per event: an array of 4 bytes
/// per event would be written and read back, in fresh pages.
fn group_by_patch(
    events: &impl EventSource,
    range: std::ops::Range<usize>,
    grid: &Grid,
    group: &mut Vec<usize>,
    sorted: &mut Vec<Event>,
    stop: Option<&AtomicBool>,
) -> bool {
    let patches = grid.patches();
    let patch_of = |i: usize| grid.patch_of(events.x(i), events.y(i)) as usize;
    // Each pass in pieces of 2^20 events, `stop` read between them.
    let pieces = || range.clone().step_by(1 << 20).map(|start| start..(start + (1 << 20)).min(range.end));
    let stopped = || stop.is_some_and(|stop| stop.load(Ordering::Relaxed));
    group.clear();
    group.resize(patches + 1, 0);
    for piece in pieces() {
        if stopped() {
            return false;
        }
        for i in piece {
            group[patch_of(i) + 1] += 1;
        }
    }
    for p in 0..patches {
        group[p + 1] += group[p];
    }
    // Each patch's next free slot, from the start of its run.
    let mut next = group[..patches].to_vec();
    sorted.truncate(range.len());
    sorted.resize(range.len(), Event::default());
    for piece in pieces() {
        if stopped() {
            return false;
        }
        for i in piece {
            let slot = &mut next[patch_of(i)];
            sorted[*slot] = Event {
                t: events.t(i),
                global: i as u64,
                x: events.x(i),
                y: events.y(i),
                p: u8::from(events.p(i) > 0),
            };
            *slot += 1;
        }
    }
    true
}

/// One window's events grouped by patch on the spot, for windows whose patches all share one
/// lookback (fixed windows, or one patch): they are then the stream's events with
/// `t_end - L <= t < t_end`, a range found by binary search, and grouping just that range
/// (in cache, on the thread that renders it) spares grouping the whole recording first. Most
/// representations render the range as it is ([`RangeGroups::range`]); the voxel grid's
/// renderer takes it grouped ([`RangeGroups::select`]).
#[derive(Debug)]
pub(crate) struct RangeGroups<'a, S> {
    events: &'a S,
    grid: &'a Grid,
    group: Vec<usize>,
    sorted: Vec<Event>,
}

impl<'a, S: EventSource> RangeGroups<'a, S> {
    /// Groups of checked `events` on `grid`'s patches, in a recycled buffer when one is kept
    /// (frames of one recording after another then group into warm pages), taken at the
    /// first [`RangeGroups::select`]: rendering a range as it is needs none.
    pub(crate) fn new(events: &'a S, grid: &'a Grid) -> Self {
        RangeGroups { events, grid, group: Vec::new(), sorted: Vec::new() }
    }

    /// The positions in the stream of the events of the window ending at `t_end` whose
    /// patches all have the lookback `lookback[0]`.
    pub(crate) fn range(&self, lookback: &[i64], t_end: i64) -> std::ops::Range<usize> {
        assert!(lookback.iter().all(|&value| value == lookback[0]), "one lookback for every patch");
        let n = self.events.len();
        self.events.lower_bound(0, n, t_end - lookback[0])..self.events.lower_bound(0, n, t_end)
    }

    /// The events the ranges are of.
    pub(crate) fn events(&self) -> &'a S {
        self.events
    }

    /// The selection of the window ending at `t_end` whose patches all have the lookback
    /// `lookback[0]`.
    pub(crate) fn select<'b>(&'b mut self, lookback: &'b [i64], t_end: i64) -> Selection<'b> {
        let range = self.range(lookback, t_end);
        let (lo, hi) = (range.start, range.end);
        if self.sorted.capacity() == 0 {
            self.sorted = EVENTS.take_largest();
        }
        group_by_patch(self.events, range, self.grid, &mut self.group, &mut self.sorted, None);
        let patches = self.grid.patches();
        let (starts, ends) = (&self.group[..patches], &self.group[1..]);
        Selection::of_ranges(starts, ends, &self.sorted, lookback, t_end, (lo as u64, hi as u64))
    }
}

impl<S> Drop for RangeGroups<'_, S> {
    fn drop(&mut self) {
        EVENTS.give(std::mem::take(&mut self.sorted));
    }
}

impl Drop for PatchIndex {
    fn drop(&mut self) {
        EVENTS.give(std::mem::take(&mut self.events));
    }
}

impl PatchIndex {
    /// `t` of `events[position]`, or i64::MAX at the end of its group (`stop`).
    fn t_at(&self, position: usize, stop: usize) -> i64 {
        if position < stop {
            self.events[position].t
        } else {
            i64::MAX
        }
    }

    /// `t` of `events[position - 1]`, or i64::MIN at the start of its group (`first`).
    fn t_before(&self, position: usize, first: usize) -> i64 {
        if position > first {
            self.events[position - 1].t
        } else {
            i64::MIN
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{config, Scene};
    use crate::Partitioner;

    #[test]
    fn cursors_select_what_the_partitioner_selects() {
        // A moving, blinking blob over noise: lookbacks shrink and grow, so starts move both ways.
        let scene = Scene::new(400_000, true);
        let (config, events) = (config(), scene.view(0..scene.len()));
        let index = PatchIndex::new(&events, &Grid::new(&config));
        let mut cursor = Cursor::new(&index);
        // A cursor placed mid-stream, as each of render_planned's runs places one.
        let mut placed: Option<Cursor> = None;
        let mut partitioner = Partitioner::new(config, None).unwrap();
        let (mut windows, mut previous, mut grown) = (0, (0, Vec::new()), 0);
        let mut check = |tick: &crate::Tick<'_>| {
            windows += 1;
            let selection = cursor.select(&index, tick.lookback, tick.t_end);
            assert_eq!(selection.indices(), tick.selection.indices(), "window {}", tick.index);
            let later = placed.get_or_insert_with(|| Cursor::at(&index, tick.t_end));
            assert_eq!(later.select(&index, tick.lookback, tick.t_end).indices(), tick.selection.indices());
            // Starts move back where a lookback grows by more than the clock's step.
            let (t_prev, lookback) = &previous;
            grown += lookback
                .iter()
                .zip(tick.lookback)
                .filter(|&(&before, &now)| now - before > tick.t_end - t_prev)
                .count();
            previous = (tick.t_end, tick.lookback.to_vec());
            if windows == 10 {
                placed = None;
            }
        };
        partitioner.push_with(&events, &mut check).unwrap();
        partitioner.flush_with(&mut check).unwrap();
        assert!(windows > 20 && grown > 0, "{windows} windows, {grown} lookbacks grown");
    }

    #[test]
    fn a_grouping_asked_to_stop_gives_up_and_one_never_asked_is_whole() {
        let scene = Scene::new(400_000, true);
        let (grid, events) = (Grid::new(&config()), scene.view(0..scene.len()));
        assert!(PatchIndex::unless_stopped(&events, &grid, Some(&AtomicBool::new(true))).is_none());
        let whole = PatchIndex::unless_stopped(&events, &grid, Some(&AtomicBool::new(false))).unwrap();
        let index = PatchIndex::new(&events, &grid);
        let order = |index: &PatchIndex| index.events.iter().map(|event| event.global).collect::<Vec<_>>();
        assert_eq!((&whole.group, order(&whole)), (&index.group, order(&index)));
    }
}
