//! Per-patch event density: reference counts, neighbourhood sums, EMA, and the window grid.

use crate::{Config, Grid};

/// Patches handled together by [`Density::update`]: a whole chunk of empty (or saturated)
/// patches skips its divisions with one test, and the loops over a chunk's lanes vectorize.
const LANES: usize = 8;

/// The density state of SPEC.md section 3, updated once per tick.
#[derive(Debug, Clone)]
pub struct Density {
    /// `N[i,j]`: events of each patch inside `[T - R, T)`, kept incrementally by the caller;
    /// integers held exactly in doubles (see [`Grid::neighbourhood_sums`]).
    counts: Vec<f64>,
    /// `Db_k`: the smoothed density of the latest tick.
    smoothed: Vec<f64>,
    ticks: u64,
}

/// What one tick's arithmetic needs, as doubles.
struct Constants {
    first: bool,
    reference: f64,
    alpha: f64,
    keep: f64,
    gamma: f64,
    /// Above this, `Db * dt_min` is surely above gamma, so `gamma / Db < dt_min`: G = dt_min
    /// without the division.
    gamma_high: f64,
    dt_min: f64,
    dt_max: f64,
}

impl Density {
    pub fn new(patches: usize) -> Self {
        Density { counts: vec![0.0; patches], smoothed: vec![0.0; patches], ticks: 0 }
    }

    /// `by` more events of `patch` inside `[T - R, T)` (fewer where negative): the counts are
    /// integers held exactly, so a patch's total added at once equals its events one by one.
    #[inline]
    pub fn shift(&mut self, patch: usize, by: i64) {
        self.counts[patch] += by as f64;
    }

    /// Computes `Db_k` and `G` for one tick whose reference span is `reference` (= R), writes
    /// each patch's lookback `L = max(G, moved)` (`moved` = `T_k - T_prev`) and returns the
    /// minimum step `min G` and the longest lookback.
    ///
    /// The arithmetic is exactly SPEC.md's: `C / (R * A)`, where `R * A` as a product of
    /// doubles equals the int64 product converted (both factors and the product are integers
    /// below 2^53, which config validation guarantees), the EMA as `alpha * Dt + (1 - alpha) *
    /// Db` (Rust never contracts this into an FMA), and `floor(clamp(gamma / Db))`. Two
    /// shortcuts give the same bits: with `C = 0` the EMA is `(1 - alpha) * Db` (adding
    /// `alpha * 0 = +0` changes no non-negative double), and `gamma / Db` is only computed for
    /// chunks with a patch between the two clamps.
    ///
    /// With `windows` false only `Db_k` is computed (`lookback` is left as it is), for a
    /// controller that chooses the windows otherwise; the result is then meaningless.
    pub fn update(
        &mut self,
        grid: &mut Grid,
        config: &Config,
        reference: i64,
        moved: i64,
        lookback: &mut [i64],
        windows: bool,
    ) -> (i64, i64) {
        let gamma = config.gamma;
        let constants = Constants {
            first: self.ticks == 0,
            reference: reference as f64,
            alpha: config.alpha,
            keep: 1.0 - config.alpha,
            gamma,
            // x = fl(Db * dt_min) > gamma * (1 + 2^-50) implies the exact product exceeds
            // gamma (x is normal there, so its relative error is below 2^-53).
            gamma_high: if gamma > 1e-300 { gamma * (1.0 + 4.0 * f64::EPSILON) } else { f64::INFINITY },
            dt_min: config.dt_min as f64,
            dt_max: config.dt_max as f64,
        };
        let (mut min_step, mut longest) = (config.dt_max, 0);
        let mut chunk =
            |counts: &[f64; LANES], area: &[f64; LANES], smoothed: &mut [f64; LANES], lookback: &mut [i64]| {
                let (mut steps, mut low) = ([0.0; LANES], [false; LANES]);
                constants.smooth(counts, area, smoothed);
                if !windows {
                    return;
                }
                constants.steps(smoothed, &mut steps, &mut low);
                // G as int64: dt_max itself below the low clamp, else floor of the clamped value
                // (which lies in [dt_min, dt_max] with dt_min >= 1: truncation is floor).
                for ((lookback, &step), &low) in lookback.iter_mut().zip(&steps).zip(&low) {
                    let step = if low { config.dt_max } else { step as i64 };
                    min_step = min_step.min(step);
                    *lookback = step.max(moved);
                    longest = longest.max(*lookback);
                }
            };
        // Row by row, as each row's neighbourhood sums come out of the grid (still in cache).
        let cols = grid.cols;
        let smoothed = &mut self.smoothed;
        grid.neighbourhood_rows(&self.counts, |i, counts, area| {
            let row = i * cols..(i + 1) * cols;
            let (smoothed, lookback) = (&mut smoothed[row.clone()], &mut lookback[row]);
            let (counts, counts_rest) = counts.as_chunks::<LANES>();
            let (area, area_rest) = area.as_chunks::<LANES>();
            let (smoothed, smoothed_rest) = smoothed.as_chunks_mut::<LANES>();
            let (lookback, lookback_rest) = lookback.split_at_mut(counts.len() * LANES);
            for (((counts, area), smoothed), lookback) in
                counts.iter().zip(area).zip(smoothed).zip(lookback.chunks_exact_mut(LANES))
            {
                chunk(counts, area, smoothed, lookback);
            }
            // The row's last patches, padded to a chunk with empty unit-area lanes.
            let lanes = counts_rest.len();
            if lanes > 0 {
                let (mut counts, mut area, mut smoothed) = ([0.0; LANES], [1.0; LANES], [0.0; LANES]);
                counts[..lanes].copy_from_slice(counts_rest);
                area[..lanes].copy_from_slice(area_rest);
                smoothed[..lanes].copy_from_slice(smoothed_rest);
                chunk(&counts, &area, &mut smoothed, lookback_rest);
                smoothed_rest.copy_from_slice(&smoothed[..lanes]);
            }
        });
        self.ticks += 1;
        (min_step, longest)
    }

    /// `Db_k` of the latest tick, row-major.
    pub fn smoothed(&self) -> &[f64] {
        &self.smoothed
    }
}

/// `max(value, floor)` for values that are never NaN (`gamma / Db` with `Db >= 0`): one
/// `maxpd`, where `f64::max` adds NaN handling that keeps the loop scalar.
#[inline]
fn at_least(value: f64, floor: f64) -> f64 {
    if value > floor {
        value
    } else {
        floor
    }
}

/// `min(value, ceiling)` for values that are never NaN.
#[inline]
fn at_most(value: f64, ceiling: f64) -> f64 {
    if value < ceiling {
        value
    } else {
        ceiling
    }
}

impl Constants {
    /// `Db_k` of one chunk from its neighbourhood counts and areas and `Db_{k-1}`.
    #[inline]
    fn smooth(&self, counts: &[f64; LANES], area: &[f64; LANES], smoothed: &mut [f64; LANES]) {
        // Counts are non-negative integers and a zero is +0.0 (all bits clear): an integer OR
        // tests the chunk in one vector operation.
        let empty = counts.iter().fold(0u64, |acc, &c| acc | c.to_bits()) == 0;
        match (self.first, empty) {
            (true, true) => smoothed.fill(0.0),
            (false, true) => smoothed.iter_mut().for_each(|d| *d *= self.keep),
            (true, false) => {
                for ((d, &c), &a) in smoothed.iter_mut().zip(counts).zip(area) {
                    *d = c / (self.reference * a);
                }
            }
            (false, false) => {
                for ((d, &c), &a) in smoothed.iter_mut().zip(counts).zip(area) {
                    *d = self.alpha * (c / (self.reference * a)) + self.keep * *d;
                }
            }
        }
    }

    /// The clamped window `min(max(gamma / Db, dt_min), dt_max)` of one chunk (not yet
    /// floored), and which lanes ask for dt_max outright (`Db * dt_max <= gamma`).
    #[inline]
    fn steps(&self, smoothed: &[f64; LANES], steps: &mut [f64; LANES], low: &mut [bool; LANES]) {
        let mut saturated = true;
        for (low, &d) in low.iter_mut().zip(smoothed) {
            *low = d * self.dt_max <= self.gamma;
            saturated &= *low | (d * self.dt_min > self.gamma_high);
        }
        if saturated {
            steps.fill(self.dt_min);
        } else {
            for (step, &d) in steps.iter_mut().zip(smoothed) {
                *step = at_most(at_least(self.gamma / d, self.dt_min), self.dt_max);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SPEC.md section 3 per patch, with no shortcut: what `update` must equal bit for bit.
    fn naive(
        config: &Config,
        sums: &[f64],
        area: &[f64],
        previous: Option<&[f64]>,
        reference: i64,
    ) -> (Vec<f64>, Vec<i64>) {
        let mut smoothed = Vec::new();
        let mut steps = Vec::new();
        for i in 0..sums.len() {
            let dt = sums[i] / (reference as f64 * area[i]);
            let d = previous.map_or(dt, |previous| config.alpha * dt + (1.0 - config.alpha) * previous[i]);
            let g = if d * config.dt_max as f64 <= config.gamma {
                config.dt_max
            } else {
                (config.gamma / d).max(config.dt_min as f64).min(config.dt_max as f64).floor() as i64
            };
            smoothed.push(d);
            steps.push(g);
        }
        (smoothed, steps)
    }

    #[test]
    fn shortcuts_change_no_bit() {
        // Counts from empty through mid densities to far past the dt_min clamp; a ragged last
        // chunk (13 x 7 patches).
        let config = Config { kernel: 3, dt_min: 100, dt_max: 50_000, ..Config::new(52, 28).unwrap() };
        let mut grid = Grid::new(&config);
        let patches = grid.patches();
        let mut density = Density::new(patches);
        let mut state = 7u64;
        let mut previous: Option<Vec<f64>> = None;
        let mut counts = vec![0i64; patches];
        let mut seen = [false; 3];
        for tick in 0..40 {
            for (patch, count) in counts.iter_mut().enumerate() {
                state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                // Bands of rows, so whole chunks of 8 (and their neighbourhoods) are empty or
                // saturated, and others mixed.
                let level = [0, 0, 0, 0, 1, 30, 5_000, 5_000, 5_000][(patch / grid.cols + tick) % 9];
                let target = (state >> 40) as i64 % (level + 1);
                while *count < target {
                    density.shift(patch, 1);
                    *count += 1;
                }
                while *count > target {
                    density.shift(patch, -1);
                    *count -= 1;
                }
            }
            let reference = 100 + tick as i64 * 10;
            let mut sums = vec![0.0; patches];
            let values: Vec<f64> = counts.iter().map(|&c| c as f64).collect();
            grid.neighbourhood_sums(&values, &mut sums);
            let (want_smoothed, want_steps) =
                naive(&config, &sums, grid.neighbourhood_area(), previous.as_deref(), reference);
            let mut lookback = vec![0; patches];
            let (min_step, longest) = density.update(&mut grid, &config, reference, 700, &mut lookback, true);
            assert!(density.smoothed().iter().zip(&want_smoothed).all(|(a, b)| a.to_bits() == b.to_bits()));
            let want_lookback: Vec<i64> = want_steps.iter().map(|&g| g.max(700)).collect();
            assert_eq!(lookback, want_lookback, "tick {tick}");
            assert_eq!(min_step, *want_steps.iter().min().unwrap());
            assert_eq!(longest, *want_lookback.iter().max().unwrap());
            seen[0] |= want_steps.contains(&config.dt_min);
            seen[1] |= want_steps.iter().any(|&g| g > config.dt_min && g < config.dt_max);
            seen[2] |= want_steps.contains(&config.dt_max);
            previous = Some(want_smoothed);
        }
        assert_eq!(seen, [true; 3], "both clamps and the range between are exercised");
    }

    #[test]
    fn empty_patches_get_the_longest_window() {
        let config = Config::new(8, 8).unwrap();
        let mut grid = Grid::new(&config);
        let mut density = Density::new(grid.patches());
        let mut lookback = vec![0; grid.patches()];
        assert_eq!(density.update(&mut grid, &config, 1000, 1000, &mut lookback, true), (config.dt_max, config.dt_max));
        assert!(density.smoothed().iter().all(|&d| d == 0.0));
    }

    #[test]
    fn window_is_gamma_over_density_clamped() {
        // One patch of 16 px, kernel 1: D = N / (R * 16).
        let config = Config { kernel: 1, ..Config::new(4, 4).unwrap() };
        let mut grid = Grid::new(&config);
        let mut density = Density::new(1);
        for _ in 0..100 {
            density.shift(0, 1);
        }
        let mut lookback = [0];
        let (step, _) = density.update(&mut grid, &config, 10_000, 1, &mut lookback, true);
        let d = 100.0 / (10_000.0 * 16.0);
        assert_eq!(density.smoothed()[0], d);
        assert_eq!(step, (1.7 / d).floor() as i64);
        // Second tick, no events left: the EMA halves the density.
        for _ in 0..100 {
            density.shift(0, -1);
        }
        density.update(&mut grid, &config, 10_000, 1, &mut lookback, true);
        assert_eq!(density.smoothed()[0], 0.5 * 0.0 + 0.5 * d);
    }
}
