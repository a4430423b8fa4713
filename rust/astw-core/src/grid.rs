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
    /// Scratch for the row-wise sums, `rows * cols`, reused every tick.
    horizontal: Vec<f64>,
    /// Scratch for the column-wise sliding sum, `cols`.
    column_window: Vec<f64>,
}

impl Grid {
    pub fn new(config: &Config) -> Self {
        let (rows, cols) = config.grid_shape();
        let s = config.patch_size as usize;
        let mut grid = Grid {
            rows,
            cols,
            column_of_x: (0..config.width).map(|x| x / config.patch_size).collect(),
            row_start_of_y: (0..config.height).map(|y| y / config.patch_size * cols as u32).collect(),
            radius: (config.kernel as usize - 1) / 2,
            neighbourhood_area: vec![0.0; rows * cols],
            horizontal: vec![0.0; rows * cols],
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
    /// the grid` (clipped, not padded). Separable sliding sums, O(patches) whatever the kernel,
    /// in whole-row operations the compiler vectorizes. The values are integer counts held in
    /// doubles: every partial sum is an integer below 2^53, so each addition and subtraction
    /// is exact and the sums equal integer arithmetic bit for bit, while the division that
    /// follows needs no int-to-double conversion (which SSE2 cannot vectorize).
    pub fn neighbourhood_sums(&mut self, values: &[f64], out: &mut [f64]) {
        let (rows, cols, r) = (self.rows, self.cols, self.radius);
        if r == 0 {
            out.copy_from_slice(values);
            return;
        }
        // Along each row: the row itself plus its copies shifted by 1..=r columns either way,
        // each pass a whole-row vector add (a sliding sum would chain every addition on the
        // one before). Costs r passes, so a very wide kernel slides instead.
        let horizontal = &mut self.horizontal;
        for (row, sums) in values.chunks_exact(cols).zip(horizontal.chunks_exact_mut(cols)) {
            if r <= SHIFTED_PASSES {
                sums.copy_from_slice(row);
                for shift in 1..=r.min(cols - 1) {
                    sums[..cols - shift].iter_mut().zip(&row[shift..]).for_each(|(s, &v)| *s += v);
                    sums[shift..].iter_mut().zip(&row[..cols - shift]).for_each(|(s, &v)| *s += v);
                }
                continue;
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
        // Down the columns: the same slide, one whole row of sums at a time.
        let window = &mut self.column_window;
        window.fill(0.0);
        for row in horizontal.chunks_exact(cols).take(r.min(rows)) {
            window.iter_mut().zip(row).for_each(|(w, &v)| *w += v);
        }
        for i in 0..rows {
            if i + r < rows {
                let entering = &horizontal[(i + r) * cols..(i + r + 1) * cols];
                window.iter_mut().zip(entering).for_each(|(w, &v)| *w += v);
            }
            out[i * cols..(i + 1) * cols].copy_from_slice(window);
            if i >= r {
                let leaving = &horizontal[(i - r) * cols..(i - r + 1) * cols];
                window.iter_mut().zip(leaving).for_each(|(w, &v)| *w -= v);
            }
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
        // Kernels 5 and 9 take the shifted passes, 11 the sliding sum; 41 is wider than the grid.
        for kernel in [5, 9, 11, 41] {
            let mut grid = Grid::new(&config(37, 23, 3, kernel));
            let values: Vec<f64> = (0..grid.patches() as i64).map(|v| ((v * 7919) % 13) as f64).collect();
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
