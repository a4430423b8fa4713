//! Windows: one tick's result, either borrowed from the partitioner ([`Tick`]) or owned
//! ([`Window`]) with lazily materialized events.

use std::sync::Arc;

use crate::frames::{renderer_for, FramesError};
use crate::lease::{Lease, Shared};
use crate::recycle::Pool;
use crate::represent::Representation;
use crate::select::Selection;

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
    /// frame too large to allocate is refused ([`FramesError::TooLarge`]).
    pub fn to_frame(&self, representation: Representation) -> Result<Vec<f32>, FramesError> {
        let Sensor { width, height, patch_size } = self.sensor;
        let mut renderer = renderer_for(representation, width, height, patch_size)?;
        let mut frame = vec![0.0; renderer.frame_len()];
        self.with_selection(|selection| renderer.render(selection, &mut frame));
        Ok(frame)
    }

    /// Calls `visit` with the window's selection (held for the call: the partitioner's trims
    /// of the events it reads wait until it returns).
    pub fn with_selection<R>(&self, visit: impl FnOnce(&Selection<'_>) -> R) -> R {
        self.lease.with_selection(visit)
    }

    /// True once the window's events are copied out of the partitioner's buffer.
    pub fn is_copied(&self) -> bool {
        self.lease.is_copied()
    }
}
