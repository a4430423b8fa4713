//! A whole recording's events grouped by patch, for rendering windows on several threads.
//!
//! The streaming partitioner's buckets change under every tick, so a window rendered on
//! another thread needs its own copy of the selection (24 bytes per selected event, and each
//! event is selected by several windows). When the whole recording is at hand, one immutable
//! copy grouped by patch serves every window instead: a worker finds a patch's selection as a
//! run of its group, with a cursor per patch that only moves forward across the worker's
//! windows (which it takes in time order) and a step back over the selected events.

use crate::select::{Selection, EVENTS};
use crate::store::Event;
use crate::{EventSource, Grid};

/// Events grouped by patch (row-major), each group in time order.
#[derive(Debug)]
pub struct PatchIndex {
    events: Vec<Event>,
    /// Patch `p`'s group is `events[group[p]..group[p + 1]]`.
    group: Vec<usize>,
}

impl PatchIndex {
    /// A stable counting sort of checked `events` by patch: two passes, no comparisons. Each
    /// pass looks the patch up again (two table reads) rather than keeping it per event: an
    /// array of 4 bytes per event would be written and read back, in fresh pages.
    pub fn new(events: &impl EventSource, grid: &Grid) -> Self {
        let patches = grid.patches();
        let patch_of = |i: usize| grid.patch_of(events.x(i), events.y(i)) as usize;
        let mut group = vec![0usize; patches + 1];
        for i in 0..events.len() {
            group[patch_of(i) + 1] += 1;
        }
        for p in 0..patches {
            group[p + 1] += group[p];
        }
        let mut next = group[..patches].to_vec();
        // A recycled buffer when one fits: frames on many recordings in a row, or the same
        // call repeated, then group into warm memory instead of faulting in fresh pages (and
        // without zeroing it first: the scatter below writes every slot).
        let mut sorted = EVENTS.take_filled(events.len(), Event::default());
        for i in 0..events.len() {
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
        PatchIndex { events: sorted, group }
    }

    pub fn patches(&self) -> usize {
        self.group.len() - 1
    }
}

/// One thread's view of a [`PatchIndex`]: where each patch's run ends (`t < t_end`) at the
/// last window it selected, and the runs of the current window.
#[derive(Debug, Clone)]
pub struct Cursor {
    ends: Vec<usize>,
    /// Per patch the timestamps around its end, `t` of `events[end]` (i64::MAX past the
    /// group) and of `events[end - 1]` (i64::MIN before it): most patches have nothing new
    /// and nothing selected in a short window, and these answer that without a cache miss
    /// into the index.
    next_t: Vec<i64>,
    last_t: Vec<i64>,
    starts: Vec<usize>,
    t_end: i64,
}

impl Cursor {
    pub fn new(index: &PatchIndex) -> Self {
        Self::at(index, i64::MIN)
    }

    /// A cursor for windows ending at `t_end` or later: each patch's end found by binary search.
    pub fn at(index: &PatchIndex, t_end: i64) -> Self {
        let patches = index.patches();
        let (events, group) = (&index.events, &index.group);
        let ends: Vec<usize> =
            (0..patches).map(|p| group[p] + events[group[p]..group[p + 1]].partition_point(|e| e.t < t_end)).collect();
        let next_t = (0..patches).map(|p| index.t_at(ends[p], group[p + 1])).collect();
        let last_t = (0..patches).map(|p| if ends[p] > group[p] { events[ends[p] - 1].t } else { i64::MIN }).collect();
        Cursor { ends, next_t, last_t, starts: vec![0; patches], t_end }
    }

    /// The selection of the window ending at `t_end` with `lookback`: per patch the events
    /// with `t_end - L <= t < t_end`. Windows must come in non-decreasing `t_end` (the ends
    /// only move forward); costs O(patches + selected + events since the previous window).
    #[allow(clippy::needless_range_loop)] // five arrays indexed by patch
    pub fn select<'a>(&'a mut self, index: &'a PatchIndex, lookback: &'a [i64], t_end: i64) -> Selection<'a> {
        assert!(t_end >= self.t_end, "a cursor takes windows in time order");
        self.t_end = t_end;
        let events = &index.events;
        for patch in 0..self.ends.len() {
            let end = &mut self.ends[patch];
            if self.next_t[patch] < t_end {
                let stop = index.group[patch + 1];
                while *end < stop && events[*end].t < t_end {
                    *end += 1;
                }
                self.next_t[patch] = index.t_at(*end, stop);
                self.last_t[patch] = events[*end - 1].t;
            }
            let since = t_end - lookback[patch];
            let mut start = *end;
            if self.last_t[patch] >= since {
                let first = index.group[patch];
                while start > first && events[start - 1].t >= since {
                    start -= 1;
                }
            }
            self.starts[patch] = start;
        }
        Selection::of_ranges(&self.starts, &self.ends, events, lookback, t_end)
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Config, EventsView, Partitioner};

    #[test]
    fn cursors_select_what_the_partitioner_selects() {
        let config = Config { dt_min: 50, t_ref: 2_000, dt_max: 2_000, patch_size: 2, ..Config::new(8, 6).unwrap() };
        let n = 3_000;
        let x: Vec<u16> = (0..n).map(|i| ((i * 7) % 8) as u16).collect();
        let y: Vec<u16> = (0..n).map(|i| ((i * 5 + i / 100) % 6) as u16).collect();
        let t: Vec<i64> = (0..n as i64).map(|i| i * 3 + (i / 400) * 500).collect();
        let p: Vec<u8> = (0..n).map(|i| (i % 3 == 0) as u8).collect();
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let index = PatchIndex::new(&events, &Grid::new(&config));
        let mut cursor = Cursor::new(&index);
        let mut partitioner = Partitioner::new(config, None).unwrap();
        let mut windows = 0;
        let mut check = |tick: &crate::Tick<'_>| {
            windows += 1;
            let selection = cursor.select(&index, tick.lookback, tick.t_end);
            assert_eq!(selection.indices(), tick.selection.indices(), "window {}", tick.index);
        };
        partitioner.push_with(&events, &mut check).unwrap();
        partitioner.flush_with(&mut check).unwrap();
        assert!(windows > 20);
    }
}
