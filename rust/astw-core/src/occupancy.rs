//! The closed-loop controller (`controller = "occupancy"`, docs/algorithm.md): each patch's
//! window is the shortest that lights half of its pixels, measured from its own events.
//!
//! A pixel is lit in `[T - L, T)` iff its latest event before `T` is at or after `T - L`, so a
//! patch needs only its `m = ceil(A / 2)` most recently fired distinct pixels: the window
//! reaching the oldest of them lights exactly `m` pixels or more (ties). They are kept as a
//! move-to-front list per patch, updated per event in stream order as events enter the
//! clock's span (events pushed ahead of the clock wait in a queue).

use std::collections::VecDeque;

use crate::{Config, EventSource, Grid};

/// An event waiting to enter: its patch, its cell in the patch (`(y % s) * s + x % s`), its
/// time.
type Pending = (u32, u32, i64);

#[derive(Debug)]
pub struct Occupancy {
    patch_size: u32,
    /// List slots per patch: `ceil(s^2 / 2)`.
    stride: usize,
    /// `m` of each patch (edge patches have fewer pixels).
    need: Vec<u32>,
    len: Vec<u32>,
    cells: Vec<u32>,
    times: Vec<i64>,
    /// Latest time of each patch's `m`-th most recent distinct pixel; `i64::MIN` until `m`
    /// distinct pixels fired.
    fill: Vec<i64>,
    /// Patches with at least one event, and with `m` distinct pixels: the start rule's counts.
    active: usize,
    filled: usize,
    queue: VecDeque<Pending>,
}

impl Occupancy {
    /// The lists of `config`'s grid, all empty; `None` if they cannot be allocated.
    pub fn new(config: &Config) -> Option<Self> {
        let (rows, cols) = config.grid_shape();
        let patches = rows * cols;
        let s = config.patch_size as usize;
        let stride = (s * s).div_ceil(2);
        let slots = patches.checked_mul(stride)?;
        let mut cells = Vec::new();
        let mut times = Vec::new();
        cells.try_reserve_exact(slots).ok()?;
        times.try_reserve_exact(slots).ok()?;
        cells.resize(slots, 0);
        times.resize(slots, 0);
        let (width, height) = (config.width as usize, config.height as usize);
        let need = (0..patches)
            .map(|patch| {
                let (i, j) = (patch / cols, patch % cols);
                let area = s.min(height - i * s) * s.min(width - j * s);
                area.div_ceil(2) as u32
            })
            .collect();
        Some(Occupancy {
            patch_size: config.patch_size,
            stride,
            need,
            len: vec![0; patches],
            cells,
            times,
            fill: vec![i64::MIN; patches],
            active: 0,
            filled: 0,
            queue: VecDeque::new(),
        })
    }

    /// Queues a checked chunk, in stream order.
    pub fn append(&mut self, events: &impl EventSource, grid: &Grid) {
        let s = self.patch_size;
        self.queue.reserve(events.len());
        events.for_each(|x, y, t, _| {
            let cell = (u32::from(y) % s) * s + u32::from(x) % s;
            self.queue.push_back((grid.patch_of(x, y), cell, t));
        });
    }

    /// Enters the queued events with `t < limit`.
    pub fn enter_below(&mut self, limit: i64) {
        while let Some(&(patch, cell, t)) = self.queue.front() {
            if t >= limit {
                break;
            }
            self.queue.pop_front();
            self.enter(patch as usize, cell, t);
        }
    }

    /// The start rule: enters queued events with `t < cap` one at a time until half of the
    /// active patches (at least one) have filled; returns the time of the event that made it.
    pub fn enter_until_half_filled(&mut self, cap: i64) -> Option<i64> {
        while let Some(&(patch, cell, t)) = self.queue.front() {
            if t >= cap {
                return None;
            }
            self.queue.pop_front();
            self.enter(patch as usize, cell, t);
            if self.filled > 0 && 2 * self.filled >= self.active {
                return Some(t);
            }
        }
        None
    }

    /// Moves `cell` to the front of `patch`'s list with time `t` (inserting it, and dropping
    /// the oldest entry of a full list, if it is not there).
    #[inline]
    fn enter(&mut self, patch: usize, cell: u32, t: i64) {
        let base = patch * self.stride;
        let (len, need) = (self.len[patch] as usize, self.need[patch] as usize);
        let at = self.cells[base..base + len].iter().position(|&c| c == cell);
        let span = match at {
            Some(at) => at + 1,
            None => {
                if len == 0 {
                    self.active += 1;
                }
                if len < need {
                    self.len[patch] += 1;
                    if len + 1 == need {
                        self.filled += 1;
                    }
                }
                (len + 1).min(need)
            }
        };
        self.cells[base..base + span].rotate_right(1);
        self.times[base..base + span].rotate_right(1);
        self.cells[base] = cell;
        self.times[base] = t;
        if self.len[patch] as usize == need {
            self.fill[patch] = self.times[base + need - 1];
        }
    }

    /// Each patch's window at tick `t_end`, `clamp(t_end - fill, dt_min, dt_max)` (dt_max for
    /// a patch not yet filled), written as the lookback `max(G, moved)`; returns `(min G,
    /// max L)`.
    pub fn steps(&self, config: &Config, t_end: i64, moved: i64, lookback: &mut [i64]) -> (i64, i64) {
        let (mut min_step, mut longest) = (config.dt_max, 0);
        for (lookback, &fill) in lookback.iter_mut().zip(&self.fill) {
            // fill < t_end, so the difference is >= 1; i64::MIN saturates to the top clamp.
            let step = t_end.saturating_sub(fill).clamp(config.dt_min, config.dt_max);
            min_step = min_step.min(step);
            *lookback = step.max(moved);
            longest = longest.max(*lookback);
        }
        (min_step, longest)
    }

    /// Events queued, not yet entered.
    pub fn queued(&self) -> usize {
        self.queue.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EventsView;

    fn fed(config: &Config, events: &[(u16, u16, i64)]) -> Occupancy {
        let grid = Grid::new(config);
        let mut occupancy = Occupancy::new(config).unwrap();
        let (x, y, t): (Vec<u16>, Vec<u16>, Vec<i64>) = (
            events.iter().map(|e| e.0).collect(),
            events.iter().map(|e| e.1).collect(),
            events.iter().map(|e| e.2).collect(),
        );
        let p = vec![1u8; x.len()];
        occupancy.append(&EventsView::from_slices(&x, &y, &t, &p), &grid);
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
