//! The closed-loop controller (`controller = "occupancy"`, docs/algorithm.md): each patch's
//! window is the shortest that lights half of its pixels, measured from its own events.
//!
//! A pixel is lit in `[T - L, T)` iff its latest event before `T` is at or after `T - L`, so a
//! patch needs only its `m = ceil(A / 2)` most recently fired distinct pixels: the window
//! reaching the oldest of them lights exactly `m` pixels or more (ties). Events enter in
//! stream order as they enter the clock's span; those pushed ahead of the clock wait as their
//! pixels' slots (or cells) only, their times (and patches) read from the partitioner's
//! stream-ordered log when they enter.

use crate::recycle::{filled, zeroed};
use crate::{Config, EventSource};

/// Each patch's recently fired pixels, in one of two layouts.
#[derive(Debug, Clone)]
enum Lists {
    /// Patch sides up to 4 (the default among them): each pixel's latest time in its own slot
    /// (`times[patch << cell_bits | cell]`, `i64::MIN` before it fires), one independent
    /// store per event where a list costs a dependent load; a patch's fill is found again
    /// from its at most 16 slots at the first tick after it had events, and a patch has many
    /// events between two ticks wherever events are dense.
    Pixels { times: Vec<i64>, cell_bits: u32, need: Vec<u8>, distinct: Vec<u8>, touched: Patches },
    /// Larger patches: a move-to-front list of `stride` cells and their times per patch.
    Wide { heads: Vec<Head>, cells: Vec<u32>, times: Vec<i64> },
}

/// A set of patches, listed in the order they joined.
#[derive(Debug, Clone, Default)]
struct Patches {
    is: Vec<bool>,
    list: Vec<u32>,
}

impl Patches {
    fn new(patches: usize) -> Option<Self> {
        Some(Patches { is: zeroed(patches)?, list: Vec::new() })
    }

    #[inline]
    fn add(&mut self, patch: usize) {
        if !self.is[patch] {
            self.is[patch] = true;
            self.list.push(patch as u32);
        }
    }
}

#[derive(Debug, Clone)]
pub struct Occupancy {
    /// List slots per patch: `ceil(s^2 / 2)`.
    stride: usize,
    /// An event's waiting entry is `of_y[y] + of_x[x]`, no division per event: its pixel's
    /// slot `patch << cell_bits | cell` with the packed times (so that entering it needs no
    /// patch), else its cell `(y % s) * s + x % s`.
    of_x: Vec<u32>,
    of_y: Vec<u32>,
    lists: Lists,
    /// Latest time of each patch's `m`-th most recent distinct pixel; `i64::MIN` until `m`
    /// distinct pixels fired.
    fill: Vec<i64>,
    /// The patches whose fill may lie within `dt_max` of the clock: the others' window is
    /// `dt_max`, written once as they leave, so that a tick costs its live patches rather
    /// than the grid (most patches are idle at any time on a real scene).
    live: Patches,
    /// The grid passed to [`Occupancy::steps`] holds `dt_max` for every patch not live.
    grid_written: bool,
    counts: Counts,
    /// The slots or cells (see `of_x`) of the events appended and not yet entered: that of
    /// global index `next` is `waiting[next - waiting_from]`.
    waiting: Vec<u32>,
    waiting_from: u64,
    /// Global index of the next event to enter.
    next: u64,
}

/// A wide list's length and `m` (edge patches have fewer pixels).
#[derive(Debug, Clone, Copy, Default)]
struct Head {
    len: u32,
    need: u32,
}

/// The start rule's counts: the events entered, those in filled patches (with `m` distinct
/// pixels), and per patch the events not yet counted as filled.
#[derive(Debug, Clone, Default)]
struct Counts {
    seen: u64,
    in_filled: u64,
    pending: Vec<u64>,
}

impl Counts {
    /// One event entered in patch `at`, which now has `distinct` of its `need` pixels.
    #[inline(always)]
    fn entered(&mut self, at: usize, distinct: usize, need: usize) {
        self.seen += 1;
        self.pending[at] += 1;
        if distinct >= need {
            self.in_filled += std::mem::take(&mut self.pending[at]);
        }
    }

    /// The start rule's condition: the filled patches hold at least half of the events (and
    /// at least one).
    fn half(&self) -> bool {
        self.in_filled > 0 && 2 * self.in_filled >= self.seen
    }
}

/// The `need`-th latest of a patch's pixel times (`need` of 1 to 8, at most 16 slots).
#[inline]
fn nth_latest(slots: &[i64], need: usize) -> i64 {
    // Sixteen slots (patch sides 3 and 4) copy as a fixed-size array: registers, not a call.
    let mut times = match <[i64; 16]>::try_from(slots) {
        Ok(all) => all,
        Err(_) => {
            let mut times = [i64::MIN; 16];
            times[..slots.len()].copy_from_slice(slots);
            times
        }
    };
    // Batcher's odd-even merge sort of 16, latest first: straight-line compare-exchanges on
    // registers, with no branch to mispredict.
    macro_rules! latest_first {
        ($(($a:literal, $b:literal)),*) => {$(
            let (x, y) = (times[$a], times[$b]);
            times[$a] = x.max(y);
            times[$b] = x.min(y);
        )*};
    }
    latest_first!(
        (0, 1),
        (2, 3),
        (4, 5),
        (6, 7),
        (8, 9),
        (10, 11),
        (12, 13),
        (14, 15),
        (0, 2),
        (1, 3),
        (4, 6),
        (5, 7),
        (8, 10),
        (9, 11),
        (12, 14),
        (13, 15),
        (1, 2),
        (5, 6),
        (9, 10),
        (13, 14),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
        (8, 12),
        (9, 13),
        (10, 14),
        (11, 15),
        (2, 4),
        (3, 5),
        (10, 12),
        (11, 13),
        (1, 2),
        (3, 4),
        (5, 6),
        (9, 10),
        (11, 12),
        (13, 14),
        (0, 8),
        (1, 9),
        (2, 10),
        (3, 11),
        (4, 12),
        (5, 13),
        (6, 14),
        (7, 15),
        (4, 8),
        (5, 9),
        (6, 10),
        (7, 11),
        (2, 4),
        (3, 5),
        (6, 8),
        (7, 9),
        (10, 12),
        (11, 13),
        (1, 2),
        (3, 4),
        (5, 6),
        (7, 8),
        (9, 10),
        (11, 12),
        (13, 14)
    );
    times[(need - 1) & 15]
}

/// The most bytes the lists may take (4 GiB holds those of a 16k x 16k sensor).
const MAX_BYTES: u128 = 1 << 32;

impl Occupancy {
    /// The lists of `config`'s grid, all empty; refused (with the reason) beyond 4 GiB or if
    /// they cannot be allocated.
    pub fn new(config: &Config) -> Result<Self, String> {
        let (rows, cols) = config.grid_shape();
        let patches = rows * cols;
        let s = config.patch_size as usize;
        let stride = (s * s).div_ceil(2);
        let cell_bits = (s * s).next_power_of_two().trailing_zeros();
        let packed = s <= 4;
        let side = config.patch_size;
        // Its pixels' times or its list's, its counts and touched flag, its fill.
        let per_patch = if packed { (8u128 << cell_bits) + 3 + 8 + 8 } else { stride as u128 * 12 + 8 + 8 + 8 };
        let bytes = patches as u128 * per_patch;
        let refused = || {
            format!(
                "needs {:.1} GB for its per-patch lists on this {} x {} sensor (patch_size {s}), over \
                 its 4 GiB limit or more than can be allocated; use controller=\"paper\" or a smaller \
                 sensor",
                bytes as f64 / 1e9,
                config.width,
                config.height
            )
        };
        if bytes > MAX_BYTES {
            return Err(refused());
        }
        let (width, height) = (config.width as usize, config.height as usize);
        let needs = (0..patches).map(|patch| {
            let (i, j) = (patch / cols, patch % cols);
            (s.min(height - i * s) * s.min(width - j * s)).div_ceil(2) as u32
        });
        let lists = if packed {
            Lists::Pixels {
                times: filled(patches << cell_bits, i64::MIN).ok_or_else(refused)?,
                cell_bits,
                need: needs.map(|need| need as u8).collect(),
                distinct: zeroed(patches).ok_or_else(refused)?,
                touched: Patches::new(patches).ok_or_else(refused)?,
            }
        } else {
            let mut heads: Vec<Head> = zeroed(patches).ok_or_else(refused)?;
            heads.iter_mut().zip(needs).for_each(|(head, need)| head.need = need);
            let cells = zeroed(patches * stride).ok_or_else(refused)?;
            Lists::Wide { heads, cells, times: zeroed(patches * stride).ok_or_else(refused)? }
        };
        Ok(Occupancy {
            stride,
            // Slots fit u32: the packed times of 4 GiB hold at most 2^29 of them.
            of_x: (0..config.width).map(|x| ((u32::from(packed) * (x / side)) << cell_bits) + x % side).collect(),
            of_y: (0..config.height)
                .map(|y| ((u32::from(packed) * (y / side * cols as u32)) << cell_bits) + y % side * side)
                .collect(),
            lists,
            fill: filled(patches, i64::MIN).ok_or_else(refused)?,
            live: Patches::new(patches).ok_or_else(refused)?,
            grid_written: false,
            counts: Counts { pending: zeroed(patches).ok_or_else(refused)?, ..Counts::default() },
            waiting: Vec::new(),
            waiting_from: 0,
            next: 0,
        })
    }

    /// Grows the waiting cells to take `events` more: false where the process has no room.
    pub fn reserve(&mut self, events: usize) -> bool {
        self.waiting.try_reserve(events).is_ok()
    }

    /// Notes the cells of a checked chunk, appended to the log after the events before it.
    pub fn append(&mut self, events: &impl EventSource) {
        // The entered prefix goes once it is the larger half: amortized O(1) per event.
        let entered = (self.next - self.waiting_from) as usize;
        if 2 * entered > self.waiting.len() {
            self.waiting.drain(..entered);
            self.waiting_from = self.next;
        }
        let (of_x, of_y) = (&self.of_x, &self.of_y);
        let cells = (0..events.len()).map(|i| of_y[usize::from(events.y(i))] + of_x[usize::from(events.x(i))]);
        self.waiting.extend(cells);
    }

    /// Global index of the next event to enter: `t` and `patches` passed to the calls that
    /// enter are the log's from there on.
    pub fn next(&self) -> u64 {
        self.next
    }

    /// Enters the waiting events with `t < limit`, and finds the fills they changed.
    pub fn enter_below(&mut self, t: &[i64], patches: &[u32], limit: i64) {
        let run = t.partition_point(|&t| t < limit);
        self.enter(&t[..run], patches, false);
        if let Lists::Pixels { times, cell_bits, need, touched, .. } = &mut self.lists {
            let slots = 1 << *cell_bits;
            for &patch in &touched.list {
                let at = patch as usize;
                let base = at << *cell_bits;
                self.fill[at] = nth_latest(&times[base..base + slots], usize::from(need[at]));
                self.live.add(at);
                touched.is[at] = false;
            }
            touched.list.clear();
        }
    }

    /// The start rule: enters waiting events with `t < cap` one at a time until the filled
    /// patches hold half of the events entered; returns the time of the event that made it.
    pub fn enter_until_half_filled(&mut self, t: &[i64], patches: &[u32], cap: i64) -> Option<i64> {
        let run = t.partition_point(|&t| t < cap);
        let entered = self.enter(&t[..run], patches, true);
        (entered > 0 && self.counts.half()).then(|| t[entered - 1])
    }

    /// The first tick is fixed: the start rule's per-patch counts go.
    pub fn started(&mut self) {
        self.counts = Counts::default();
    }

    /// Enters the next waiting events (their times `t` and `patches`, in order): each its
    /// pixel's latest time, or moved to the front of its patch's list (inserted, dropping the
    /// oldest entry of a full list, if it is not there). With the start rule (`starting`),
    /// counts the events in filled patches and stops after the event that makes them half of
    /// those entered; returns how many were entered.
    fn enter(&mut self, t: &[i64], patches: &[u32], starting: bool) -> usize {
        let stop = |counts: &Counts| starting && counts.half();
        let from = (self.next - self.waiting_from) as usize;
        let cells = &self.waiting[from..from + t.len()];
        let events = t.iter().zip(&patches[..t.len()]).zip(cells);
        let (fill, live, counts) = (&mut self.fill, &mut self.live, &mut self.counts);
        let mut entered = 0;
        match &mut self.lists {
            Lists::Pixels { times, cell_bits, need, distinct, touched } => {
                let bits = *cell_bits;
                for ((&t, _), &slot) in events {
                    let patch = slot >> bits;
                    let at = patch as usize;
                    let slot = &mut times[slot as usize];
                    if starting {
                        // Only the start rule counts distinct pixels.
                        distinct[at] += u8::from(*slot == i64::MIN);
                        counts.entered(at, usize::from(distinct[at]), usize::from(need[at]));
                    }
                    *slot = t;
                    if !touched.is[at] {
                        touched.is[at] = true;
                        touched.list.push(patch);
                    }
                    entered += 1;
                    if stop(counts) {
                        break;
                    }
                }
            }
            Lists::Wide { heads, cells, times } => {
                let stride = self.stride;
                for ((&t, &patch), &cell) in events {
                    let patch = patch as usize;
                    let Head { len, need } = heads[patch];
                    let (len, need) = (len as usize, need as usize);
                    let base = patch * stride;
                    let (cells, times) = (&mut cells[base..base + stride], &mut times[base..base + stride]);
                    let at = cells[..len].iter().position(|&c| c == cell);
                    let span = at.map_or((len + 1).min(need), |at| at + 1);
                    // Entries 0 .. span - 1 move down one (the last of a full list falls off).
                    for i in (1..span).rev() {
                        cells[i] = cells[i - 1];
                        times[i] = times[i - 1];
                    }
                    cells[0] = cell;
                    times[0] = t;
                    if at.is_none() {
                        heads[patch].len = span as u32;
                    }
                    if starting {
                        counts.entered(patch, span.max(len), need);
                    }
                    if span.max(len) == need {
                        fill[patch] = times[need - 1];
                        live.add(patch);
                    }
                    entered += 1;
                    if stop(counts) {
                        break;
                    }
                }
            }
        }
        self.next += entered as u64;
        entered
    }

    /// Each patch's window at tick `t_end`, `clamp(t_end - fill, dt_min, dt_max)` (dt_max for
    /// a patch not yet filled), written as the lookback `max(G, moved)`; returns `(min G,
    /// max L)`. `lookback` is the grid of the last call (untouched since), and `moved` at
    /// most `dt_max` (the clock never steps further): only live patches are written.
    pub fn steps(&mut self, config: &Config, t_end: i64, moved: i64, lookback: &mut [i64]) -> (i64, i64) {
        debug_assert!(moved <= config.dt_max);
        let live = &mut self.live;
        if !self.grid_written {
            lookback.fill(config.dt_max);
            self.grid_written = true;
        }
        // G = t_end - clamp(fill, t_end - dt_max, t_end - dt_min): the clamp on the time
        // instead of the gap, so an unfilled patch (i64::MIN) lands on dt_max with no overflow.
        let (low, high) = (t_end - config.dt_max, t_end - config.dt_min);
        let (mut latest_fill, mut longest) = (low, 0);
        let mut at = 0;
        while let Some(&patch) = live.list.get(at) {
            let patch = patch as usize;
            let fill = self.fill[patch];
            if fill <= low {
                // G = dt_max from now on, until the patch fills again.
                lookback[patch] = config.dt_max;
                live.is[patch] = false;
                live.list.swap_remove(at);
                continue;
            }
            let fill = fill.min(high);
            latest_fill = latest_fill.max(fill);
            lookback[patch] = (t_end - fill).max(moved);
            longest = longest.max(lookback[patch]);
            at += 1;
        }
        if live.list.len() < lookback.len() {
            longest = config.dt_max;
        }
        (t_end - latest_fill, longest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{EventsView, Grid};

    /// An occupancy fed `events`, with the stream-ordered times and patches a log keeps.
    struct Fed {
        occupancy: Occupancy,
        t: Vec<i64>,
        patches: Vec<u32>,
    }

    impl Fed {
        fn new(config: &Config, events: &[(u16, u16, i64)]) -> Self {
            let grid = Grid::new(config);
            let mut occupancy = Occupancy::new(config).unwrap();
            let (x, y, t): (Vec<u16>, Vec<u16>, Vec<i64>) = (
                events.iter().map(|e| e.0).collect(),
                events.iter().map(|e| e.1).collect(),
                events.iter().map(|e| e.2).collect(),
            );
            let p = vec![1u8; x.len()];
            occupancy.append(&EventsView::from_slices(&x, &y, &t, &p));
            let patches = (0..x.len()).map(|i| grid.patch_of(x[i], y[i])).collect();
            Fed { occupancy, t, patches }
        }

        fn waiting(&self) -> (&[i64], &[u32]) {
            let next = self.occupancy.next() as usize;
            (&self.t[next..], &self.patches[next..])
        }

        fn enter_below(&mut self, limit: i64) {
            let next = self.occupancy.next() as usize;
            self.occupancy.enter_below(&self.t[next..], &self.patches[next..], limit);
        }

        fn enter_until_half_filled(&mut self, cap: i64) -> Option<i64> {
            let next = self.occupancy.next() as usize;
            self.occupancy.enter_until_half_filled(&self.t[next..], &self.patches[next..], cap)
        }

        fn steps(&mut self, config: &Config, t_end: i64, moved: i64, lookback: &mut [i64]) -> (i64, i64) {
            self.occupancy.steps(config, t_end, moved, lookback)
        }
    }

    /// One 2 x 2 patch (m = 2): the window reaches the second most recent distinct pixel; a
    /// pixel firing again moves to the front instead of counting twice.
    #[test]
    fn window_reaches_the_mth_most_recent_distinct_pixel() {
        let config = Config { patch_size: 2, dt_min: 1, dt_max: 1_000, ..Config::new(2, 2).unwrap() };
        let mut occupancy = Fed::new(&config, &[(0, 0, 10), (0, 0, 20), (1, 0, 30), (1, 0, 40), (0, 0, 50)]);
        let mut lookback = [0];
        occupancy.enter_below(21);
        // One distinct pixel only: not filled, dt_max.
        assert_eq!(occupancy.steps(&config, 21, 1, &mut lookback), (1_000, 1_000));
        occupancy.enter_below(41);
        // Pixels (1,0) at 40 and (0,0) at 20: the window must reach t = 20.
        assert_eq!(occupancy.steps(&config, 41, 1, &mut lookback), (21, 21));
        occupancy.enter_below(51);
        // (0,0) at 50, (1,0) at 40.
        assert_eq!(occupancy.steps(&config, 51, 1, &mut lookback), (11, 11));
        // Moved as the floor of the lookback, and the clamps (ticks only move forward).
        assert_eq!(occupancy.steps(&config, 51, 30, &mut lookback), (11, 30));
        assert_eq!(occupancy.steps(&config, 5_000, 1, &mut lookback), (1_000, 1_000));
    }

    /// A full list drops its oldest pixel; edge patches need half of their own pixels.
    #[test]
    fn full_lists_drop_the_oldest_and_edges_need_half_their_pixels() {
        // 3 x 2 sensor, patch 2: patches of 4 px (m = 2) and an edge patch of 2 px (m = 1).
        let config = Config { patch_size: 2, kernel: 1, dt_min: 1, dt_max: 1_000, ..Config::new(3, 2).unwrap() };
        let mut occupancy = Fed::new(&config, &[(0, 0, 1), (1, 0, 2), (0, 1, 3), (2, 1, 4)]);
        occupancy.enter_below(5);
        let mut lookback = [0, 0];
        // Patch 0 holds (0,1)@3 and (1,0)@2; (0,0)@1 was dropped. The edge patch: (2,1)@4.
        assert_eq!(occupancy.steps(&config, 5, 1, &mut lookback), (1, 3));
        assert_eq!(lookback, [3, 1]);
    }

    /// The sorting network gives the `need`-th latest of any slots, ties and unfired
    /// pixels included.
    #[test]
    fn nth_latest_is_the_sorted_slots_need_th() {
        let mut next = crate::testing::xorshift();
        for round in 0..20_000 {
            let len = [1, 4, 16][round % 3];
            // Few distinct values, so that ties are common; some pixels never fired.
            let slots: Vec<i64> =
                (0..len).map(|_| if next().is_multiple_of(5) { i64::MIN } else { (next() % 12) as i64 - 3 }).collect();
            let mut sorted = slots.clone();
            sorted.sort_unstable_by(|a, b| b.cmp(a));
            for need in 1..=len.min(8) {
                assert_eq!(nth_latest(&slots, need), sorted[need - 1], "{slots:?}, need {need}");
            }
        }
    }

    #[test]
    fn start_rule_waits_until_the_filled_patches_hold_half_of_the_events() {
        let config = Config { patch_size: 2, kernel: 1, ..Config::new(4, 2).unwrap() };
        // Patch 1 repeats one pixel (never filled); patch 0 fills at t = 3 with 2 of 5 events,
        // and holds 3 of 6 after t = 4.
        let events = [(2, 0, 1), (2, 0, 1), (2, 0, 1), (0, 0, 2), (1, 0, 3), (0, 0, 4), (3, 0, 9)];
        let mut occupancy = Fed::new(&config, &events);
        assert_eq!(occupancy.enter_until_half_filled(100), Some(4));
        assert_eq!(occupancy.waiting().0.len(), 1);
        // Nothing fills before the cap.
        let mut occupancy = Fed::new(&config, &[(0, 0, 1), (2, 0, 1), (1, 0, 200)]);
        assert_eq!(occupancy.enter_until_half_filled(100), None);
        assert_eq!(occupancy.waiting().0.len(), 1);
    }
}
