//! Per-patch event density: reference counts, neighbourhood sums, EMA, and the window grid.

use crate::{Config, Grid};

/// The density state of SPEC.md section 3, updated once per tick.
#[derive(Debug, Clone)]
pub struct Density {
    /// `N[i,j]`: events of each patch inside `[T - R, T)`, kept incrementally by the caller;
    /// integers held exactly in doubles (see [`Grid::neighbourhood_sums`]).
    counts: Vec<f64>,
    /// `C[i,j]`: scratch for the neighbourhood sums of `counts`.
    neighbourhood: Vec<f64>,
    /// `Db_k`: the smoothed density of the latest tick.
    smoothed: Vec<f64>,
    /// `G[i,j]`: the window each patch asks for at the latest tick.
    steps: Vec<i64>,
    ticks: u64,
}

impl Density {
    pub fn new(patches: usize) -> Self {
        Density {
            counts: vec![0.0; patches],
            neighbourhood: vec![0.0; patches],
            smoothed: vec![0.0; patches],
            steps: vec![0; patches],
            ticks: 0,
        }
    }

    /// An event of `patch` entered `[T - R, T)`.
    #[inline]
    pub fn enter(&mut self, patch: u32) {
        self.counts[patch as usize] += 1.0;
    }

    /// An event of `patch` left `[T - R, T)`.
    #[inline]
    pub fn leave(&mut self, patch: u32) {
        self.counts[patch as usize] -= 1.0;
    }

    /// Computes `Db_k` and `G` for one tick whose reference span is `reference` (= R) and
    /// returns the minimum step `min G`. The arithmetic is exactly SPEC.md's: one division per
    /// patch, `C / (R * A)`, where `R * A` as a product of doubles equals the int64 product
    /// converted (both factors and the product are integers below 2^53, which config
    /// validation guarantees, so the product is exact), the EMA as `alpha * Dt + (1 - alpha) * Db` (Rust
    /// never contracts this into an FMA), and `floor(clamp(gamma / Db))`.
    pub fn update(&mut self, grid: &mut Grid, config: &Config, reference: i64) -> i64 {
        grid.neighbourhood_sums(&self.counts, &mut self.neighbourhood);
        let (alpha, gamma) = (config.alpha, config.gamma);
        let (dt_min, dt_max) = (config.dt_min as f64, config.dt_max as f64);
        let keep = 1.0 - alpha;
        let first = self.ticks == 0;
        let reference = reference as f64;
        let cells = self.neighbourhood.iter().zip(grid.neighbourhood_area()).zip(self.smoothed.iter_mut());
        if first {
            cells.for_each(|((&count, &area), smoothed)| *smoothed = count / (reference * area));
        } else {
            for ((&count, &area), smoothed) in cells {
                *smoothed = alpha * (count / (reference * area)) + keep * *smoothed;
            }
        }
        // Δt = γ / D clamped to [dt_min, dt_max]; D * dt_max <= γ (D = 0 included) means dt_max.
        // Both sides are computed and one selected, so the loop has no branch to mispredict.
        let mut min_step = config.dt_max;
        for (step, &smoothed) in self.steps.iter_mut().zip(&self.smoothed) {
            // floor(): the clamped value is in [dt_min, dt_max] with dt_min >= 1, and for a
            // positive double truncation toward zero (`as`) is floor, without a libm call.
            let window = (gamma / smoothed).max(dt_min).min(dt_max) as i64;
            *step = if smoothed * dt_max <= gamma { config.dt_max } else { window };
            min_step = min_step.min(*step);
        }
        self.ticks += 1;
        min_step
    }

    /// `Db_k` of the latest tick, row-major.
    pub fn smoothed(&self) -> &[f64] {
        &self.smoothed
    }

    /// `G` of the latest tick, row-major.
    pub fn steps(&self) -> &[i64] {
        &self.steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_patches_get_the_longest_window() {
        let config = Config::new(8, 8).unwrap();
        let mut grid = Grid::new(&config);
        let mut density = Density::new(grid.patches());
        assert_eq!(density.update(&mut grid, &config, 1000), config.dt_max);
        assert!(density.smoothed().iter().all(|&d| d == 0.0));
    }

    #[test]
    fn window_is_gamma_over_density_clamped() {
        // One patch of 16 px, kernel 1: D = N / (R * 16).
        let config = Config { kernel: 1, ..Config::new(4, 4).unwrap() };
        let mut grid = Grid::new(&config);
        let mut density = Density::new(1);
        for _ in 0..100 {
            density.enter(0);
        }
        let step = density.update(&mut grid, &config, 10_000);
        let d = 100.0 / (10_000.0 * 16.0);
        assert_eq!(density.smoothed()[0], d);
        assert_eq!(step, (1.7 / d).floor() as i64);
        // Second tick, no events left: the EMA halves the density.
        for _ in 0..100 {
            density.leave(0);
        }
        density.update(&mut grid, &config, 10_000);
        assert_eq!(density.smoothed()[0], 0.5 * 0.0 + 0.5 * d);
    }
}
