//! # astw-core
//!
//! The exact engine of Adaptive Spatial-Temporal Windows (ASTW, CVPR 2026) for event cameras:
//! every patch of the pixel plane gets its own window `Δt = γ / D` from its smoothed event
//! density `D`, and one shared clock advances by the smallest window. `SPEC.md` fixes the
//! arithmetic; this crate follows it to the bit. No Python here: the `astw-py` crate binds it.

mod clock;
mod config;
mod density;
mod dtype;
mod events;
mod filters;
mod fork;
mod frames;
mod grid;
pub mod interrupt;
pub mod io;
mod occupancy;
mod partition;
mod recycle;
mod represent;
mod retrieval;
mod rvt;
mod steps;
#[cfg(test)]
mod testing;
mod window;

pub use clock::Clock;
pub use config::{
    sensor_side, threads_for, Config, ConfigError, Controller, Parameters, MAX_SPAN, MOST_THREADS, SENSOR_SIDE,
};
pub use density::Density;
pub use dtype::{narrow_i16, narrow_u8, Cell, DtypeError, FrameDtype};
pub use events::EVENT_RECORD_SIZE;
pub use events::{EventRange, EventSource, EventsView, Folds, InputError, RecordsView, TIME_LIMIT};
pub use filters::{BackgroundActivity, Filter, FilterError, Filtered, HotPixels, Refractory};
pub use fork::after_fork;
pub use frames::{frames, prefault_while, ticks, FramePlan, FrameSlots, FrameStream, Frames, FramesError};
pub use grid::Grid;
pub use partition::Partitioner;
pub use recycle::{pooled_bytes, release_memory};
pub use represent::{Renderer, Representation, RepresentationError};
pub use retrieval::buckets::{Buckets, Event};
pub use retrieval::index::{Cursor, PatchIndex};
pub use retrieval::select::Selection;
pub use rvt::{rvt_histogram, rvt_stacked_histogram, HistogramError};
pub use steps::{Steps, STEP_EVENTS, STEP_WINDOWS, STEP_WINDOW_BYTES};
pub use window::{RestoreError, Sensor, Tick, Window};
