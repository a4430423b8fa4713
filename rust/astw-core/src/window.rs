//! Windows: one tick's result, either borrowed from the partitioner ([`Tick`]) or owned
//! ([`Window`]) with lazily materialized events.

use std::sync::Arc;

use thiserror::Error;

use crate::events::EVENT_RECORD_SIZE;
use crate::recycle::Pool;
use crate::represent::{renderer_for, Representation, RepresentationError};
use crate::retrieval::buckets::Event;
use crate::retrieval::lease::{Lease, Shared};
use crate::retrieval::select::{CopiedRuns, Selection};
use crate::{Cell, EventSource, RecordsView};

/// A tick as the partitioner computes it, borrowed: valid during the visit only. Frames and
/// statistics are computed straight from it, without copying events.
#[derive(Debug, Clone, Copy)]
pub struct Tick<'a> {
    /// `k`
    pub index: u64,
    /// `T_k`: exclusive end shared by all patches.
    pub t_end: i64,
    /// `T_{k-1}` (`t_start` for k = 0).
    pub t_prev: i64,
    /// `T_{k+1}`: the next tick, already fixed by this tick's minimum step.
    pub t_next: i64,
    /// True for the stream's final window (emitted by flush, past the last event).
    pub last: bool,
    /// `L`, row-major `(gy, gx)`.
    pub lookback: &'a [i64],
    /// `Db_k`, row-major `(gy, gx)`.
    pub density: &'a [f64],
    pub selection: Selection<'a>,
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    pub(crate) sensor: Sensor,
    /// The buckets the selection reads, for a window to keep reading them.
    pub(crate) shared: &'a Arc<Shared>,
    /// `T_k - max(L)`: the earliest start of the tick's patch windows.
    pub(crate) start: i64,
}

/// Sensor size and patch side, so a window can render itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sensor {
    pub width: u32,
    pub height: u32,
    pub patch_size: u32,
}

impl Tick<'_> {
    /// An owned window. Its events stay in the partitioner's buffer, read from there while
    /// the window lives, until the partitioner needs the room or goes away: then they are
    /// copied out (24 bytes each), so a window may be kept as long as wanted.
    pub fn to_window(&self) -> Window {
        Window {
            index: self.index,
            t_end: self.t_end,
            t_prev: self.t_prev,
            rows: self.rows,
            cols: self.cols,
            sensor: self.sensor,
            density: {
                let mut density = DENSITIES.take(self.density.len());
                density.extend_from_slice(self.density);
                density
            },
            lease: Lease::new(self.shared, &self.selection, self.start),
            given: None,
        }
    }
}

/// One ASTW window, owned. Its selected events are found when asked for (see
/// [`Tick::to_window`] for where they are kept).
#[derive(Debug, Clone)]
pub struct Window {
    pub index: u64,
    pub t_end: i64,
    pub t_prev: i64,
    pub rows: usize,
    pub cols: usize,
    pub sensor: Sensor,
    density: Vec<f64>,
    lease: Arc<Lease>,
    /// A restored window's indices and records as they were given: answered as they are, so
    /// that what the parts claim (a span of stream positions) never sizes an allocation.
    given: Option<Box<(Vec<i64>, Vec<u8>)>>,
}

/// Recycled density grids of dropped windows (see [`crate::recycle`]).
static DENSITIES: Pool<f64> = Pool::new();

impl Drop for Window {
    fn drop(&mut self) {
        DENSITIES.give(std::mem::take(&mut self.density));
    }
}

impl Window {
    /// `L`, row-major `(rows, cols)`.
    pub fn lookback(&self) -> &[i64] {
        self.lease.lookback()
    }

    /// `Db_k`, row-major `(rows, cols)`.
    pub fn density(&self) -> &[f64] {
        &self.density
    }

    /// The window as a frame of `representation`, `(channels, height, width)` row-major; a
    /// frame too large to allocate is refused ([`RepresentationError::TooLarge`]).
    pub fn to_frame<C: Cell>(&self, representation: Representation) -> Result<Vec<C>, RepresentationError> {
        let Sensor { width, height, patch_size } = self.sensor;
        let mut renderer = renderer_for(representation, (width, height, patch_size), Some(size_of::<C>()))?;
        let mut frame = vec![C::default(); renderer.frame_len()];
        self.with_selection(|selection| renderer.render(selection, &mut frame));
        Ok(frame)
    }

    /// [`Window::to_frame`] into `out` (`(C, H, W)` of the representation, any contents:
    /// cleared first).
    pub fn render_into<C: Cell>(
        &self,
        representation: Representation,
        out: &mut [C],
    ) -> Result<(), RepresentationError> {
        let Sensor { width, height, patch_size } = self.sensor;
        let mut renderer = renderer_for(representation, (width, height, patch_size), None)?;
        assert_eq!(out.len(), renderer.frame_len(), "out holds one frame");
        out.fill(C::default());
        self.with_selection(|selection| renderer.render(selection, out));
        Ok(())
    }

    /// Calls `visit` with the window's selection (held for the call: the partitioner's trims
    /// of the events it reads wait until it returns).
    pub fn with_selection<R>(&self, visit: impl FnOnce(&Selection<'_>) -> R) -> R {
        self.lease.with_selection(visit)
    }

    /// Stream positions of the selected events, ascending (see [`Selection::indices`]).
    pub fn indices(&self) -> Vec<i64> {
        match &self.given {
            Some(given) => given.0.clone(),
            None => self.with_selection(|selection| selection.indices()),
        }
    }

    /// [`Window::indices`] written to the front of `out`: how many, or `Err(count)`, nothing
    /// written, where `out` holds fewer than the `count` selected (see
    /// [`Selection::indices_into`]).
    pub fn indices_into(&self, out: &mut [i64]) -> Result<usize, usize> {
        match &self.given {
            Some(given) => {
                let count = given.0.len();
                out.get_mut(..count).ok_or(count)?.copy_from_slice(&given.0);
                Ok(count)
            }
            None => self.with_selection(|selection| selection.indices_into(out)),
        }
    }

    /// [`Window::indices`], or `None` where the process has no room left for them.
    pub fn try_indices(&self) -> Option<Vec<i64>> {
        match &self.given {
            Some(given) => try_copy(&given.0),
            None => self.with_selection(|selection| selection.try_indices()),
        }
    }

    /// [`Window::records`], or `None` where the process has no room left for them.
    pub fn try_records(&self) -> Option<Vec<u8>> {
        match &self.given {
            Some(given) => try_copy(&given.1),
            None => self.with_selection(|selection| selection.try_records()),
        }
    }

    /// The selected events in stream order as packed `EVENT_DTYPE` records.
    pub fn records(&self) -> Vec<u8> {
        match &self.given {
            Some(given) => given.1.clone(),
            None => self.with_selection(|selection| selection.records()),
        }
    }

    /// True once the window's events are copied out of the partitioner's buffer.
    pub fn is_copied(&self) -> bool {
        self.lease.is_copied()
    }

    /// A window rebuilt from what it shows (what a Python `Window` pickles): its grids, and
    /// its selected events as their stream positions `indices` (ascending) with their
    /// `records` (`EVENT_DTYPE`, [`EVENT_RECORD_SIZE`] bytes each, the same order). It holds
    /// them as a copy, as a window kept past `dt_max` does. Parts that no window could have
    /// (grids of the wrong size, an event outside its patch's window) are refused.
    ///
    /// ```
    /// use astw_core::{Config, EventsView, Partitioner, Window};
    /// let (x, y, t, p) = ([1u16, 6], [1u16, 3], [0i64, 900], [1u8, 0]);
    /// let mut partitioner = Partitioner::new(Config::new(8, 8).unwrap(), None).unwrap();
    /// partitioner.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
    /// let window = partitioner.flush().unwrap().remove(0);
    /// let indices = window.with_selection(|selection| selection.indices());
    /// let records = window.with_selection(|selection| selection.records());
    /// let copy = Window::restore(
    ///     (window.index, window.t_prev, window.t_end), window.sensor,
    ///     window.lookback(), window.density(), &indices, &records,
    /// ).unwrap();
    /// assert_eq!(copy.with_selection(|selection| selection.indices()), vec![0, 1]);
    /// ```
    pub fn restore(
        (index, t_prev, t_end): (u64, i64, i64),
        sensor: Sensor,
        lookback: &[i64],
        density: &[f64],
        indices: &[i64],
        records: &[u8],
    ) -> Result<Window, RestoreError> {
        let invalid = |what: String| Err(RestoreError(what));
        let Sensor { width, height, patch_size } = sensor;
        if !(1..=65535).contains(&width) || !(1..=65535).contains(&height) || patch_size == 0 {
            return invalid(format!("a {width} x {height} sensor in patches of {patch_size}"));
        }
        let (rows, cols) = (height.div_ceil(patch_size) as usize, width.div_ceil(patch_size) as usize);
        if lookback.len() != rows * cols || density.len() != rows * cols {
            let (l, d) = (lookback.len(), density.len());
            return invalid(format!("{l} lookbacks and {d} densities for a {rows} x {cols} grid"));
        }
        if let Some(&bad) = lookback.iter().find(|&&lookback| lookback < 1 || t_end.checked_sub(lookback).is_none()) {
            return invalid(format!("a lookback of {bad} at t_end = {t_end}"));
        }
        if records.len() != indices.len() * EVENT_RECORD_SIZE || indices.len() > u32::MAX as usize {
            return invalid(format!("{} bytes of records for {} indices", records.len(), indices.len()));
        }
        if indices.first().is_some_and(|&first| first < 0) || indices.windows(2).any(|pair| pair[0] >= pair[1]) {
            return invalid("indices that are not ascending stream positions".into());
        }
        let patch_of = |x: u16, y: u16| (y as usize / patch_size as usize) * cols + x as usize / patch_size as usize;
        let view = RecordsView::new(records).map_err(|error| RestoreError(error.to_string()))?;
        let mut events = Vec::with_capacity(indices.len());
        for (i, &global) in indices.iter().enumerate() {
            let (x, y, t, p) = (view.x(i), view.y(i), view.t(i), view.p(i));
            let inside = u32::from(x) < width && u32::from(y) < height && p <= 1;
            if !inside || t >= t_end || t < t_end - lookback[patch_of(x, y)] {
                return invalid(format!("event {global} (x={x}, y={y}, t={t}, p={p}) outside its patch's window"));
            }
            events.push(Event { t, global: global as u64, x, y, p });
        }
        let copy = CopiedRuns::grouped(&events, rows * cols, |event| patch_of(event.x, event.y));
        let range = match (indices.first(), indices.last()) {
            (Some(&first), Some(&last)) => (first as u64, last as u64 + 1),
            _ => (0, 0),
        };
        let mut grid = DENSITIES.take(density.len());
        grid.extend_from_slice(density);
        // Ascending indices as many as their span: every position of the range is selected.
        let whole = range.1 - range.0 == indices.len() as u64;
        let lease = Lease::restored(lookback.to_vec(), t_end, (range, whole), copy);
        let given = Some(Box::new((indices.to_vec(), records.to_vec())));
        Ok(Window { index, t_end, t_prev, rows, cols, sensor, density: grid, lease, given })
    }
}

/// Parts that no window could have, given to [`Window::restore`].
#[derive(Debug, Error, PartialEq, Eq)]
#[error("not the parts of an astw Window: {0}")]
pub struct RestoreError(pub String);

/// A copy of `values`, or `None` where the process has no room left for it.
fn try_copy<T: Copy>(values: &[T]) -> Option<Vec<T>> {
    let mut copy = Vec::new();
    copy.try_reserve_exact(values.len()).ok()?;
    copy.extend_from_slice(values);
    Some(copy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{config, Scene};
    use crate::{Config, Partitioner};

    fn parts(window: &Window) -> (Vec<i64>, Vec<u8>) {
        window.with_selection(|selection| (selection.indices(), selection.records()))
    }

    fn restore(window: &Window, lookback: &[i64], indices: &[i64], records: &[u8]) -> Result<Window, RestoreError> {
        let ticks = (window.index, window.t_prev, window.t_end);
        Window::restore(ticks, window.sensor, lookback, window.density(), indices, records)
    }

    /// A window rebuilt from its indices and records selects, counts and renders exactly as
    /// the original, whether that one still read the buffer or held a copy, and whether its
    /// patches had several lookbacks or one (a whole range of the stream).
    #[test]
    fn restored_windows_equal_their_originals() {
        let scene = Scene::new(400_000, true);
        let kinds = [
            Representation::Count,
            Representation::TimeSurface,
            Representation::Voxel { bins: 3 },
            Representation::StackedHistogram { bins: 2, cutoff: 3 },
        ];
        for config in [config(), Config { dt_min: 5_000, dt_max: 5_000, ..config() }] {
            let mut partitioner = Partitioner::new(config, None).unwrap();
            partitioner.hold = 0;
            let mut windows = partitioner.push(&scene.view(0..scene.len())).unwrap();
            windows.extend(partitioner.flush().unwrap());
            assert!(windows.iter().any(Window::is_copied) && windows.iter().any(|window| !window.is_copied()));
            for window in &windows {
                let (indices, records) = parts(window);
                let restored = restore(window, window.lookback(), &indices, &records).unwrap();
                // Whole once its indices leave no gap, as every window of one lookback does.
                let whole = restored.with_selection(|selection| selection.is_whole());
                assert_eq!(whole, indices.windows(2).all(|pair| pair[1] == pair[0] + 1));
                assert!(whole || !window.with_selection(|selection| selection.is_whole()));
                for window in [window, &restored] {
                    // Into a reused buffer: the indices, and nothing written past them or into
                    // a buffer too short.
                    let mut out = vec![-1; indices.len() + 9];
                    assert_eq!(window.indices_into(&mut out), Ok(indices.len()));
                    assert_eq!((&out[..indices.len()], &out[indices.len()..]), (&indices[..], &[-1; 9][..]));
                    let mut short = vec![-1; indices.len().saturating_sub(1)];
                    let refused =
                        window.indices_into(&mut short).map_err(|count| (count, short.iter().all(|&i| i == -1)));
                    assert_eq!(refused, if indices.is_empty() { Ok(0) } else { Err((indices.len(), true)) });
                }
                assert_eq!(parts(&restored), (indices, records), "window {}", window.index);
                assert_eq!(restored.with_selection(|s| s.count()), window.with_selection(|s| s.count()));
                assert_eq!((restored.lookback(), restored.density()), (window.lookback(), window.density()));
                for kind in kinds {
                    assert_eq!(restored.to_frame::<f32>(kind).unwrap(), window.to_frame::<f32>(kind).unwrap());
                }
            }
        }
    }

    #[test]
    fn parts_no_window_could_have_are_refused() {
        let scene = Scene::new(200_000, false);
        let mut partitioner = Partitioner::new(config(), None).unwrap();
        let window = partitioner.push(&scene.view(0..scene.len())).unwrap().remove(3);
        let (indices, records) = parts(&window);
        assert!(indices.len() > 2);
        let lookback = window.lookback().to_vec();
        let mut swapped = indices.clone();
        swapped.swap(0, 1);
        let shorter = vec![1; lookback.len()];
        let refused = [
            restore(&window, &lookback[1..], &indices, &records),
            restore(&window, &lookback, &swapped, &records),
            restore(&window, &lookback, &indices, &records[1..]),
            restore(&window, &shorter, &indices, &records),
            restore(&window, &vec![0; lookback.len()], &indices, &records),
        ];
        for (case, result) in refused.into_iter().enumerate() {
            let error = result.expect_err("refused");
            assert!(error.to_string().starts_with("not the parts of an astw Window"), "case {case}: {error}");
        }
        let sensor = Sensor { width: 0, ..window.sensor };
        let ticks = (window.index, window.t_prev, window.t_end);
        assert!(Window::restore(ticks, sensor, &lookback, window.density(), &indices, &records).is_err());
    }
}
