//! The closed-loop controller (`controller = "occupancy"`, docs/algorithm.md): each patch's
//! window is the shortest that lights half of its pixels, measured from its own events.
//!
//! A pixel is lit in `[T - L, T)` iff its latest event before `T` is at or after `T - L`, so a
//! patch needs only its `m = ceil(A / 2)` most recently fired distinct pixels: the window
//! reaching the oldest of them lights exactly `m` pixels or more (ties). They are kept as a
//! move-to-front list per patch, updated per event in stream order as events enter the
//! clock's span (events pushed ahead of the clock wait in a queue).

use crate::{Config, EventSource};

/// An event waiting to enter: its patch, its cell in the patch (`(y % s) * s + x % s`), its
/// time.
type Pending = (u32, u32, i64);

/// The move-to-front lists, in one of two layouts.
#[derive(Debug)]
enum Lists {
    /// Up to 8 entries of cells below 256 (patch sides up to 4, the default among them): a
    /// list is the bytes of one word, searched and moved without a branch, and each pixel's
    /// latest time sits in its own slot (`times[patch * 2^cell_bits + cell]`).
    Packed { patches: Vec<Packed>, times: Vec<i64> },
    /// Any patch side: `stride` cells and their times per patch, in list order.
    Wide { heads: Vec<Head>, cells: Vec<u32>, times: Vec<i64> },
}

#[derive(Debug)]
pub struct Occupancy {
    /// List slots per patch: `ceil(s^2 / 2)`.
    stride: usize,
    /// Bits of a cell index (`ceil(log2(s^2))`), the packed layout's time slots per patch.
    cell_bits: u32,
    /// `x % s` and `(y % s) * s` by coordinate: a cell without a division per event.
    cell_of_x: Vec<u32>,
    cell_of_y: Vec<u32>,
    lists: Lists,
    /// Latest time of each patch's `m`-th most recent distinct pixel; `i64::MIN` until `m`
    /// distinct pixels fired.
    fill: Vec<i64>,
    counts: Counts,
    /// Events pushed and not yet entered, from `queue[head]` on.
    queue: Vec<Pending>,
    head: usize,
}

/// A wide list's length and `m` (edge patches have fewer pixels).
#[derive(Debug, Clone, Copy, Default)]
struct Head {
    len: u32,
    need: u32,
}

/// A packed list (its cells, most recent first, as the bytes of `order`), its length and `m`.
#[derive(Debug, Clone, Copy, Default)]
struct Packed {
    order: u64,
    len: u32,
    need: u32,
}

/// Patches with at least one event, and with `m` distinct pixels: the start rule's counts.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    active: usize,
    filled: usize,
}

impl Counts {
    /// A list of length `len` grew by one entry.
    #[inline(always)]
    fn grew(&mut self, len: usize, need: usize) {
        self.active += usize::from(len == 0);
        self.filled += usize::from(len + 1 == need);
    }
}

/// A zeroed vector of `len` items, or `None` if it cannot be allocated.
fn zeroed<T: Clone + Default>(len: usize) -> Option<Vec<T>> {
    let mut items = Vec::new();
    items.try_reserve_exact(len).ok()?;
    items.resize(len, T::default());
    Some(items)
}

/// [`Occupancy::enter`] on a packed list (bytes of `word`, `len` of them valid): returns the
/// span of entries that moved, whether `cell` was there, and the new word.
#[inline]
fn packed_enter(word: u64, len: usize, need: usize, cell: u8) -> (usize, bool, u64) {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGHS: u64 = 0x8080_8080_8080_8080;
    let valid = if len >= 8 { u64::MAX } else { (1u64 << (8 * len)) - 1 };
    // Bytes equal to `cell` become zero; the lowest flagged zero byte is exact (a false flag
    // needs a borrow from a true zero below it).
    let x = word ^ (ONES * u64::from(cell));
    let zeros = x.wrapping_sub(ONES) & !x & HIGHS & valid;
    let found = zeros != 0;
    let span = if found { zeros.trailing_zeros() as usize / 8 + 1 } else { (len + 1).min(need) };
    let moved = if span >= 8 { u64::MAX } else { (1u64 << (8 * span)) - 1 };
    ((span), found, ((word << 8) & moved) | (word & !moved) | u64::from(cell))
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
        let per_patch = if packed { (8u128 << cell_bits) + 8 } else { stride as u128 * 12 };
        let bytes = patches as u128 * (per_patch + 24);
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
            let mut lists: Vec<Packed> = zeroed(patches).ok_or_else(refused)?;
            lists.iter_mut().zip(needs).for_each(|(list, need)| list.need = need);
            Lists::Packed { patches: lists, times: zeroed(patches << cell_bits).ok_or_else(refused)? }
        } else {
            let mut heads: Vec<Head> = zeroed(patches).ok_or_else(refused)?;
            heads.iter_mut().zip(needs).for_each(|(head, need)| head.need = need);
            let cells = zeroed(patches * stride).ok_or_else(refused)?;
            Lists::Wide { heads, cells, times: zeroed(patches * stride).ok_or_else(refused)? }
        };
        Ok(Occupancy {
            stride,
            cell_bits,
            cell_of_x: (0..config.width).map(|x| x % config.patch_size).collect(),
            cell_of_y: (0..config.height).map(|y| y % config.patch_size * config.patch_size).collect(),
            lists,
            fill: vec![i64::MIN; patches],
            counts: Counts::default(),
            queue: Vec::new(),
            head: 0,
        })
    }

    /// Queues a checked chunk, in stream order, with its events' `patches` (the log's).
    pub fn append(&mut self, events: &impl EventSource, patches: &[u32]) {
        // The entered prefix goes once it is the larger half: amortized O(1) per event.
        if 2 * self.head > self.queue.len() {
            self.queue.drain(..self.head);
            self.head = 0;
        }
        self.queue.reserve(events.len());
        let (of_x, of_y) = (&self.cell_of_x, &self.cell_of_y);
        let mut patches = patches.iter();
        events.for_each(|x, y, t, _| {
            let cell = of_y[usize::from(y)] + of_x[usize::from(x)];
            let patch = *patches.next().expect("one patch per event");
            self.queue.push((patch, cell, t));
        });
    }

    /// Enters the queued events with `t < limit`.
    pub fn enter_below(&mut self, limit: i64) {
        let pending = &self.queue[self.head..];
        let run = pending.partition_point(|&(_, _, t)| t < limit);
        self.enter(run, |_| false);
    }

    /// The start rule: enters queued events with `t < cap` one at a time until half of the
    /// active patches (at least one) have filled; returns the time of the event that made it.
    pub fn enter_until_half_filled(&mut self, cap: i64) -> Option<i64> {
        let pending = &self.queue[self.head..];
        let run = pending.partition_point(|&(_, _, t)| t < cap);
        let half = |counts: &Counts| counts.filled > 0 && 2 * counts.filled >= counts.active;
        let entered = self.enter(run, half);
        (entered > 0 && half(&self.counts)).then(|| self.queue[self.head - 1].2)
    }

    /// Enters the next `run` queued events in order, each moved to the front of its patch's
    /// list (inserted, dropping the oldest entry of a full list, if it is not there), until
    /// `stop` holds after one; returns how many were entered.
    fn enter(&mut self, run: usize, stop: impl Fn(&Counts) -> bool) -> usize {
        let events = &self.queue[self.head..self.head + run];
        let (fill, counts) = (&mut self.fill, &mut self.counts);
        let mut entered = 0;
        match &mut self.lists {
            Lists::Packed { patches, times } => {
                let bits = self.cell_bits;
                for &(patch, cell, t) in events {
                    let at = patch as usize;
                    let list = &mut patches[at];
                    let (len, need) = (list.len as usize, list.need as usize);
                    let base = at << bits;
                    times[base + cell as usize] = t;
                    let (span, found, word) = packed_enter(list.order, len, need, cell as u8);
                    let grown = span.max(len);
                    list.order = word;
                    list.len = grown as u32;
                    if !found {
                        counts.grew(len, need);
                    }
                    if grown == need {
                        fill[at] = times[base + ((word >> (8 * (need - 1))) & 0xff) as usize];
                    }
                    entered += 1;
                    if stop(counts) {
                        break;
                    }
                }
            }
            Lists::Wide { heads, cells, times } => {
                let stride = self.stride;
                for &(patch, cell, t) in events {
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
                        counts.grew(len, need);
                        heads[patch].len = span as u32;
                    }
                    if span.max(len) == need {
                        fill[patch] = times[need - 1];
                    }
                    entered += 1;
                    if stop(counts) {
                        break;
                    }
                }
            }
        }
        self.head += entered;
        entered
    }

    /// Each patch's window at tick `t_end`, `clamp(t_end - fill, dt_min, dt_max)` (dt_max for
    /// a patch not yet filled), written as the lookback `max(G, moved)`; returns `(min G,
    /// max L)`.
    pub fn steps(&self, config: &Config, t_end: i64, moved: i64, lookback: &mut [i64]) -> (i64, i64) {
        // G = t_end - clamp(fill, t_end - dt_max, t_end - dt_min): the clamp on the time
        // instead of the gap, so an unfilled patch (i64::MIN) lands on dt_max with no overflow.
        let (low, high) = (t_end - config.dt_max, t_end - config.dt_min);
        let (mut latest_fill, mut longest) = (low, 0);
        for (lookback, &fill) in lookback.iter_mut().zip(&self.fill) {
            let fill = fill.max(low).min(high);
            latest_fill = latest_fill.max(fill);
            *lookback = (t_end - fill).max(moved);
            longest = longest.max(*lookback);
        }
        (t_end - latest_fill, longest)
    }

    /// Events queued, not yet entered.
    pub fn queued(&self) -> usize {
        self.queue.len() - self.head
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{EventsView, Grid};

    fn fed(config: &Config, events: &[(u16, u16, i64)]) -> Occupancy {
        let grid = Grid::new(config);
        let mut occupancy = Occupancy::new(config).unwrap();
        let (x, y, t): (Vec<u16>, Vec<u16>, Vec<i64>) = (
            events.iter().map(|e| e.0).collect(),
            events.iter().map(|e| e.1).collect(),
            events.iter().map(|e| e.2).collect(),
        );
        let p = vec![1u8; x.len()];
        let events = EventsView::from_slices(&x, &y, &t, &p);
        let patches: Vec<u32> = (0..x.len()).map(|i| grid.patch_of(x[i], y[i])).collect();
        occupancy.append(&events, &patches);
        occupancy
    }

    /// One 2 x 2 patch (m = 2): the window reaches the second most recent distinct pixel; a
    /// pixel firing again moves to the front instead of counting twice.
    #[test]
    fn window_reaches_the_mth_most_recent_distinct_pixel() {
        let config = Config { patch_size: 2, dt_min: 1, dt_max: 1_000, ..Config::new(2, 2).unwrap() };
        let mut occupancy = fed(&config, &[(0, 0, 10), (0, 0, 20), (1, 0, 30), (1, 0, 40), (0, 0, 50)]);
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
        // The clamps, and moved as the floor of the lookback.
        assert_eq!(occupancy.steps(&config, 5_000, 1, &mut lookback), (1_000, 1_000));
        assert_eq!(occupancy.steps(&config, 51, 30, &mut lookback), (11, 30));
    }

    /// A full list drops its oldest pixel; edge patches need half of their own pixels.
    #[test]
    fn full_lists_drop_the_oldest_and_edges_need_half_their_pixels() {
        // 3 x 2 sensor, patch 2: patches of 4 px (m = 2) and an edge patch of 2 px (m = 1).
        let config = Config { patch_size: 2, kernel: 1, dt_min: 1, dt_max: 1_000, ..Config::new(3, 2).unwrap() };
        let mut occupancy = fed(&config, &[(0, 0, 1), (1, 0, 2), (0, 1, 3), (2, 1, 4)]);
        occupancy.enter_below(5);
        let mut lookback = [0, 0];
        // Patch 0 holds (0,1)@3 and (1,0)@2; (0,0)@1 was dropped. The edge patch: (2,1)@4.
        assert_eq!(occupancy.steps(&config, 5, 1, &mut lookback), (1, 3));
        assert_eq!(lookback, [3, 1]);
    }

    #[test]
    fn start_rule_waits_for_half_of_the_active_patches() {
        let config = Config { patch_size: 2, kernel: 1, ..Config::new(4, 2).unwrap() };
        // Patch 0 fills at t = 2 while patch 1 is active: 1 of 2 is half.
        let mut occupancy = fed(&config, &[(0, 0, 1), (2, 0, 1), (1, 0, 2), (3, 0, 9)]);
        assert_eq!(occupancy.enter_until_half_filled(100), Some(2));
        assert_eq!(occupancy.queued(), 1);
        // Nothing fills before the cap.
        let mut occupancy = fed(&config, &[(0, 0, 1), (2, 0, 1), (1, 0, 200)]);
        assert_eq!(occupancy.enter_until_half_filled(100), None);
        assert_eq!(occupancy.queued(), 1);
    }
}
