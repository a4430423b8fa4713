//! The clock's reference span moved on by patch rather than by event, where a tick moves many.
//!
//! Every tick, the events below it enter `[T - R, T)` (and their buckets' entered parts) and
//! those below `T - R` leave it. Event by event that is four scattered read-modify-writes per
//! entering event (the patch's count, its entered events, its newest timestamp and its window
//! start) and one per leaving event, all on the calling thread. A fine grid's ticks come
//! seldom and each moves about as many events as the grid has patches or more, so there they
//! are tallied instead: each thread counts its share of the entering and leaving events by
//! patch in its own scratch (one 16-byte slot per patch: a counter increment and a store per
//! event), and one pass over the grid hands each patch its totals. The counts are integers,
//! so adding a patch's total at once gives the same doubles as adding its events one by one.

use super::buckets::Band;

/// A tick moving fewer events than this many per patch goes event by event: the pass over
/// the grid would cost more than the tally saves. (The tests tally nearly every tick.)
#[cfg(not(test))]
const TALLY_PER_PATCH: usize = 1;
#[cfg(test)]
const TALLY_PER_PATCH: usize = 0;

/// Fewer moving events than this are tallied on the calling thread alone: waking a worker
/// would cost more than its share. Each further part also counts at least as many events as
/// the grid has patches, since the pass over the grid reads every part (and so that the
/// parts' scratch stays within the events' own memory on many threads).
#[cfg(not(test))]
const PARALLEL_TALLY: usize = 1 << 15;
#[cfg(test)]
const PARALLEL_TALLY: usize = 8;

/// Whether a tick moving `events` events over a grid of `patches` goes by tally (never where
/// a patch's count could overflow its counter).
pub(super) fn pays(events: usize, patches: usize) -> bool {
    events >= TALLY_PER_PATCH * patches && events > 0 && u32::try_from(events).is_ok()
}

/// One patch's share of a tick's moving events, as one thread counted them.
#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    entering: u32,
    leaving: u32,
    /// The timestamp of the share's last entering event of the patch (meaningful where
    /// `entering > 0`).
    last: i64,
}

/// The threads' per-patch counts of one tick's moving events, kept for the next tick and
/// the next log (all zero between ticks).
#[derive(Debug, Default)]
pub(super) struct Tally {
    parts: Vec<Vec<Slot>>,
    /// The parts the last count used.
    used: usize,
}

impl Tally {
    /// Counts the entering events' `patches` (at timestamps `t`) and the `leaving` events'
    /// by patch of a grid of `grid` patches: in one share per thread of `pool` plus the
    /// calling thread's where they are many, else on the calling thread; each share is a
    /// contiguous run of each list, so that the last share with a patch's events holds its
    /// newest.
    pub(super) fn count(
        &mut self,
        grid: usize,
        (patches, t): (&[u32], &[i64]),
        leaving: &[u32],
        pool: Option<&rayon::ThreadPool>,
    ) {
        let moving = patches.len() + leaving.len();
        let parts = match pool {
            Some(pool) if moving >= PARALLEL_TALLY => (pool.current_num_threads() + 1).min(moving / grid.max(1)),
            _ => 1,
        }
        .max(1);
        if self.parts.len() < parts {
            self.parts.resize_with(parts, Vec::new);
        }
        for part in &mut self.parts[..parts] {
            if part.len() != grid {
                *part = vec![Slot::default(); grid];
            }
        }
        self.used = parts;
        let share = |of: usize, part: usize| of * part / parts..of * (part + 1) / parts;
        let work = |part: usize, slots: &mut [Slot]| {
            let entering = share(patches.len(), part);
            for (&patch, &t) in patches[entering.clone()].iter().zip(&t[entering]) {
                let slot = &mut slots[patch as usize];
                slot.entering += 1;
                slot.last = t;
            }
            for &patch in &leaving[share(leaving.len(), part)] {
                slots[patch as usize].leaving += 1;
            }
        };
        let (first, rest) = self.parts[..parts].split_first_mut().expect("at least one part");
        match pool {
            Some(pool) if parts > 1 => pool.in_place_scope(|scope| {
                let work = &work;
                for (index, slots) in rest.iter_mut().enumerate() {
                    scope.spawn(move |_| work(index + 1, slots));
                }
                work(0, first);
            }),
            _ => work(0, first),
        }
    }

    /// Hands each patch its totals of the last count, clearing them: its entering events to
    /// its bucket in `band` (the whole grid; `tracking` as the buckets are) and its change in
    /// events inside the span to `shift(patch, entering - leaving)`, where nonzero.
    pub(super) fn apply(&mut self, band: &mut Band<'_>, tracking: bool, mut shift: impl FnMut(usize, i64)) {
        let parts = &mut self.parts[..self.used];
        let grid = parts.first().map_or(0, Vec::len);
        for patch in 0..grid {
            let (mut entering, mut leaving, mut last) = (0u32, 0u32, i64::MIN);
            for part in parts.iter_mut() {
                let slot = std::mem::take(&mut part[patch]);
                if slot.entering > 0 {
                    (entering, last) = (entering + slot.entering, slot.last);
                }
                leaving += slot.leaving;
            }
            if entering > 0 {
                band.enter_run(patch, entering as usize, last, tracking);
            }
            let by = i64::from(entering) - i64::from(leaving);
            if by != 0 {
                shift(patch, by);
            }
        }
        self.used = 0;
    }

    /// Bytes of scratch held.
    pub(super) fn bytes(&self) -> usize {
        self.parts.iter().map(|part| part.capacity() * std::mem::size_of::<Slot>()).sum()
    }
}

#[cfg(test)]
mod tests {
    use crate::retrieval::log::EventLog;
    use crate::{Config, EventsView, Grid};

    #[test]
    fn a_tally_moves_the_span_as_its_events_one_by_one_do() {
        let grid = Grid::new(&Config::new(64, 32).unwrap());
        let patches = grid.patches();
        // Bursts over a few patches between sparse stretches: ticks that move many events,
        // few, or none, in runs of one patch and spread over all.
        let mut state = 7u64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            state >> 33
        };
        let n = 30_000;
        let mut t: Vec<i64> = (0..n).map(|_| (next() % 300_000) as i64).collect();
        t.sort_unstable();
        let x: Vec<u16> = t.iter().map(|&t| if t % 100_000 < 20_000 { 8 } else { (next() % 64) as u16 }).collect();
        let y: Vec<u16> = (0..n).map(|_| (next() % 32) as u16).collect();
        let p = vec![1u8; n];
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let run = |tallied: bool, threads: usize| {
            let mut log = EventLog::with_threads(patches, true, threads).unwrap();
            log.append(&events, &grid, true);
            log.buckets().want_bits();
            let (mut entered, mut left, mut counts) = (0, 0, vec![0i64; patches]);
            let mut seen = Vec::new();
            for tick in 1..200 {
                let t_end = tick * 1_500;
                let (entering, leaving) = (log.run_below(entered, t_end), log.run_below(left, t_end - 4_000));
                (entered, left) = log.move_runs(entering, leaving, tallied, |patch, by| counts[patch] += by);
                let lookback: Vec<i64> = (0..patches as i64).map(|patch| 500 + (patch * tick) % 3_000).collect();
                log.select(t_end, &lookback, 3_500, t_end + 1_500, 3_500);
                let buckets = log.buckets();
                let (words, base) = buckets.selected.bits.words(0, entered);
                seen.push((
                    counts.clone(),
                    buckets.entered.clone(),
                    buckets.newest.clone(),
                    buckets.selected.first.clone(),
                    (words.to_vec(), base),
                ));
            }
            seen
        };
        let by_event = run(false, 1);
        assert_eq!(run(true, 1), by_event);
        assert_eq!(run(true, 2), by_event);
    }
}
