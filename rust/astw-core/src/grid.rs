//! Patch geometry: which patch a pixel falls in, patch areas, and exact neighbourhood sums.

use crate::Config;

/// Kernel radii up to this sum each row by shifted whole-row adds; wider ones slide.
const SHIFTED_PASSES: usize = 4;

/// The patch grid of a sensor: `rows` x `cols` square patches of side `patch_size`, the last
/// row and column smaller when the side does not divide the sensor.
#[derive(Debug, Clone)]
pub struct Grid {
    pub rows: usize,
    pub cols: usize,
    /// `x // s` for every column and `(y // s) * gx` for every row of the sensor: two loads
    /// instead of two integer divisions per event.
    column_of_x: Vec<u32>,
    row_start_of_y: Vec<u32>,
    radius: usize,
    /// `A[i,j]`: sensor pixels in the clipped neighbourhood of each patch (constant, so computed once).
    neighbourhood_area: Vec<f64>,
    /// Scratch for the row-wise sums of the `min(2r + 1, rows)` rows a column sum needs,
    /// reused every tick.
    horizontal: Vec<f64>,
    /// Scratch for the column-wise sliding sum, `cols`.
    column_window: Vec<f64>,
}

impl Grid {
    pub fn new(config: &Config) -> Self {
        let (rows, cols) = config.grid_shape();
        let s = config.patch_size as usize;
        let radius = (config.kernel as usize - 1) / 2;
        let mut grid = Grid {
            rows,
            cols,
            column_of_x: (0..config.width).map(|x| x / config.patch_size).collect(),
            row_start_of_y: (0..config.height).map(|y| y / config.patch_size * cols as u32).collect(),
            radius,
            neighbourhood_area: vec![0.0; rows * cols],
            horizontal: vec![0.0; (2 * radius + 1).min(rows) * cols],
            column_window: vec![0.0; cols],
        };
        let side = |index: usize, extent: usize| (extent - index * s).min(s) as f64;
        let area: Vec<f64> = (0..rows)
            .flat_map(|i| (0..cols).map(move |j| (i, j)))
            .map(|(i, j)| side(i, config.height as usize) * side(j, config.width as usize))
            .collect();
        let mut neighbourhood_area = vec![0.0; rows * cols];
        grid.neighbourhood_sums(&area, &mut neighbourhood_area);
        grid.neighbourhood_area = neighbourhood_area;
        grid
    }

    pub fn patches(&self) -> usize {
        self.rows * self.cols
    }

    /// Row-major patch index of pixel (x, y) of the sensor: `(y // s) * gx + x // s`.
    #[inline]
    pub fn patch_of(&self, x: u16, y: u16) -> u32 {
        self.row_start_of_y[usize::from(y)] + self.column_of_x[usize::from(x)]
    }

    pub fn neighbourhood_area(&self) -> &[f64] {
        &self.neighbourhood_area
    }

    /// `out[i,j] = sum of values over the patches (a,b) with |a-i| <= r, |b-j| <= r inside
    /// the grid` (clipped, not padded); see [`Grid::neighbourhood_rows`].
    pub fn neighbourhood_sums(&mut self, values: &[f64], out: &mut [f64]) {
        let cols = self.cols;
        self.neighbourhood_rows(values, |i, sums, _| out[i * cols..(i + 1) * cols].copy_from_slice(sums));
    }

    /// Calls `visit(i, sums, area)` for each patch row `i` in order, with the row's
    /// neighbourhood sums of `values` (as [`Grid::neighbourhood_sums`]) and its neighbourhood
    /// areas. Separable sliding sums, O(patches) whatever the kernel, in whole-row operations
    /// the compiler vectorizes; a row's sums are handed over as soon as they are known, and
    /// only the `2r + 1` rows of row-wise sums a column sum still needs are kept, so the
    /// per-tick grid work streams through the counts once, with no whole-grid scratch to fall
    /// out of cache on large sensors. The values are integer counts
    /// held in doubles: every partial sum is an integer below 2^53, so each addition and
    /// subtraction is exact and the sums equal integer arithmetic bit for bit, while the
    /// division that follows needs no int-to-double conversion (which SSE2 cannot vectorize).
    pub fn neighbourhood_rows(&mut self, values: &[f64], mut visit: impl FnMut(usize, &[f64], &[f64])) {
        let (rows, cols, r) = (self.rows, self.cols, self.radius);
        let Grid { horizontal, column_window: window, neighbourhood_area: area, .. } = self;
        let area_of = |i: usize| &area[i * cols..(i + 1) * cols];
        if r == 0 {
            values.chunks_exact(cols).enumerate().for_each(|(i, row)| visit(i, row, area_of(i)));
            return;
        }
        // Row k's row-wise sums live in slot k % held until row k + r's column sum is done.
        let held = horizontal.len() / cols;
        let slot = |k: usize| (k % held) * cols..(k % held + 1) * cols;
        window.fill(0.0);
        for k in 0..r.min(rows) {
            row_sums(&values[k * cols..(k + 1) * cols], &mut horizontal[slot(k)], r);
            window.iter_mut().zip(&horizontal[slot(k)]).for_each(|(w, &v)| *w += v);
        }
        // Down the columns: the same slide, one whole row of sums at a time.
        for i in 0..rows {
            if i + r < rows {
                let k = i + r;
                row_sums(&values[k * cols..(k + 1) * cols], &mut horizontal[slot(k)], r);
                window.iter_mut().zip(&horizontal[slot(k)]).for_each(|(w, &v)| *w += v);
            }
            visit(i, window, area_of(i));
            if i >= r {
                window.iter_mut().zip(&horizontal[slot(i - r)]).for_each(|(w, &v)| *w -= v);
            }
        }
    }
}

/// Along one row: the row itself plus its copies shifted by 1..=r columns either way, each
/// pass a whole-row vector add (a sliding sum would chain every addition on the one before).
/// Costs r passes, so a very wide kernel slides instead.
fn row_sums(row: &[f64], sums: &mut [f64], r: usize) {
    let cols = row.len();
    if r <= SHIFTED_PASSES {
        sums.copy_from_slice(row);
        for shift in 1..=r.min(cols - 1) {
            sums[..cols - shift].iter_mut().zip(&row[shift..]).for_each(|(s, &v)| *s += v);
            sums[shift..].iter_mut().zip(&row[..cols - shift]).for_each(|(s, &v)| *s += v);
        }
        return;
    }
    let mut window: f64 = row[..r.min(cols)].iter().sum();
    for j in 0..cols {
        if j + r < cols {
            window += row[j + r];
        }
        sums[j] = window;
        if j >= r {
            window -= row[j - r];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(width: u32, height: u32, patch_size: u32, kernel: u32) -> Config {
        Config { patch_size, kernel, ..Config::new(width, height).unwrap() }
    }

    #[test]
    fn edge_patches_are_smaller() {
        // 30 x 22 with s = 4: the last column is 2 px wide, the last row 2 px high.
        let grid = Grid::new(&config(30, 22, 4, 1));
        assert_eq!((grid.rows, grid.cols), (6, 8));
        let area = grid.neighbourhood_area();
        assert_eq!(area[0], 16.0);
        assert_eq!(area[7], 8.0);
        assert_eq!(area[5 * 8], 8.0);
        assert_eq!(area[5 * 8 + 7], 4.0);
        assert_eq!(area.iter().sum::<f64>(), 30.0 * 22.0);
    }

    #[test]
    fn sums_match_brute_force_with_clipping() {
        // Kernels 3, 5 and 9 take the shifted passes, 11 the sliding sum; 41 is wider than the
        // grid; 23 x 37 in patches of 3 is 8 rows, fewer than the 9 row-wise sums of kernel 9.
        for kernel in [3, 5, 9, 11, 41] {
            let mut grid = Grid::new(&config(37, 23, 3, kernel));
            // Rows that differ (a linear map mod 13 over 13 columns made every row alike, so
            // errors down the columns cancelled out).
            let values: Vec<f64> = (0..grid.patches() as i64).map(|v| ((v * v * 7919 + 3 * v) % 17) as f64).collect();
            let mut out = vec![0.0; grid.patches()];
            grid.neighbourhood_sums(&values, &mut out);
            let (rows, cols, r) = (grid.rows as i64, grid.cols as i64, (kernel as i64 - 1) / 2);
            for i in 0..rows {
                for j in 0..cols {
                    let mut expected = 0.0;
                    for a in (i - r).max(0)..=(i + r).min(rows - 1) {
                        for b in (j - r).max(0)..=(j + r).min(cols - 1) {
                            expected += values[(a * cols + b) as usize];
                        }
                    }
                    assert_eq!(out[(i * cols + j) as usize], expected, "kernel {kernel} at ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn patch_of_is_row_major() {
        let grid = Grid::new(&config(30, 22, 4, 3));
        assert_eq!(grid.patch_of(0, 0), 0);
        assert_eq!(grid.patch_of(29, 0), 7);
        assert_eq!(grid.patch_of(5, 9), 2 * 8 + 1);
    }
}
