//! A whole recording through a partitioner a bounded piece at a time: the one loop behind
//! `astw.partition` and the frames of a recording.

use crate::events::{EventRange, InputError};
use crate::window::Tick;
use crate::{Controller, EventSource, Partitioner};

/// Events handed to the partitioner per step: windows come out as they complete, so what one
/// step returns stays bounded whatever the recording's length.
pub const STEP_EVENTS: usize = 1 << 16;

/// Stream time one step covers at most, in units of the shortest window a stretch without
/// events can have (`dt_min`; `dt_max` for a count of events): a step returns every window it
/// completes at once, each with its grids, and across a pause at short windows those would be
/// millions. So a step returns at most `2 * STEP_WINDOWS + 1` windows (plus, with a count of
/// events, one per count of its events).
pub const STEP_WINDOWS: i64 = 64;

/// Bytes of windows a step of a recording returns at most, where its windows are large (a
/// fine grid's grids, or a count of a few events closing a window per few events): fewer
/// windows per step then, three at the least.
pub const STEP_WINDOW_BYTES: usize = 1 << 28;

/// Where a recording's partitioning stands: the next event to push, and whether the stream
/// has been flushed.
///
/// ```
/// use astw_core::{Config, EventsView, Partitioner, Steps};
/// let mut partitioner = Partitioner::new(Config::new(8, 8).unwrap(), None).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let events = EventsView::from_slices(&x, &y, &t, &p);
/// let mut steps = Steps::new(&partitioner, &events, 1).unwrap();
/// let mut ticks = Vec::new();
/// while steps.step(&mut partitioner, &events, |tick| ticks.push(tick.t_end)).unwrap() {}
/// assert_eq!(ticks, vec![1_000, 109_800]);
/// ```
#[derive(Debug, Clone)]
pub struct Steps {
    next: usize,
    chunk: usize,
    flushed: bool,
    /// Stream time a step covers at most, in units of `dt_min`.
    windows: i64,
    /// Whether the stream ends with these events (a recording) or goes on (a live chunk).
    ends: bool,
    /// Whether each piece is checked again before it is taken: where the caller's code runs
    /// between steps, and may change the arrays.
    recheck: bool,
}

impl Steps {
    /// Checks the whole recording against `partitioner` (so a bad recording fails before its
    /// first window) and starts at its first event; `chunk` events at most per step, and the
    /// windows of a step within [`STEP_WINDOW_BYTES`] (or three).
    pub fn new(partitioner: &Partitioner, events: &impl EventSource, chunk: usize) -> Result<Self, InputError> {
        partitioner.check(events)?;
        let within = (STEP_WINDOW_BYTES / partitioner.window_bytes()).saturating_sub(1) / 2;
        let windows = STEP_WINDOWS.min(i64::try_from(within).unwrap_or(i64::MAX));
        let steps = Self::live(partitioner, windows);
        Ok(Steps { chunk: steps.chunk.min(chunk.max(1)), ends: true, ..steps })
    }

    /// [`Steps::new`] of a recording its caller has checked already.
    pub(crate) fn checked(chunk: usize) -> Self {
        Steps { next: 0, chunk: chunk.max(1), flushed: false, windows: STEP_WINDOWS, ends: true, recheck: false }
    }

    /// Steps over one chunk of a live stream that `partitioner` has checked, each completing
    /// at most `2 * windows + 1` windows (3 for `windows` below 1; no flush at the end): at
    /// most `STEP_EVENTS` events and `windows` idle windows of stream time per step, and with
    /// a count of events half of both, so that the windows the events close stay within the
    /// other half (for `windows >= 2`; a step always takes one event at least).
    pub(crate) fn live(partitioner: &Partitioner, windows: i64) -> Self {
        let windows = windows.max(1);
        let (chunk, windows) = match partitioner.config().controller {
            Controller::Events(count) => {
                let half = (windows / 2).max(1);
                (usize::try_from(half.unsigned_abs().saturating_mul(count)).unwrap_or(usize::MAX), half)
            }
            _ => (STEP_EVENTS, windows),
        };
        Steps { next: 0, chunk: chunk.clamp(1, STEP_EVENTS), flushed: false, windows, ends: false, recheck: true }
    }

    /// Events pushed so far.
    pub fn position(&self) -> usize {
        self.next
    }

    /// One engine call: a watermark across a pause, a piece of at most `chunk` events and
    /// `STEP_WINDOWS * dt_min` of stream time, or at the end the flush. Hands every tick it
    /// completes to `visit`; false once the stream was flushed (nothing was done). A piece
    /// the buffer has no room to grow by is refused ([`InputError::BufferGrowth`]), with
    /// nothing changed; a step its caller interrupts ([`crate::interrupt`]) ends the stream.
    /// `events` must be the recording [`Steps::new`] checked.
    pub fn step(
        &mut self,
        partitioner: &mut Partitioner,
        events: &impl EventSource,
        visit: impl FnMut(&Tick<'_>),
    ) -> Result<bool, InputError> {
        let reach = self.reach(partitioner, events)?;
        self.take(partitioner, events, reach, visit)
    }

    /// What the next step does, the next piece checked again where the caller's code runs
    /// between steps (Python's arrays may have changed since the steps began: read as they
    /// are now, they would give silently wrong windows, or events past the sensor).
    pub(crate) fn reach(&self, partitioner: &Partitioner, events: &impl EventSource) -> Result<Reach, InputError> {
        if self.flushed {
            return Ok(Reach::Done);
        }
        if partitioner.past_horizon() && self.next < events.len() {
            // No tick is wanted any more ([`Partitioner::stop_after`]): the rest is counted.
            return Ok(Reach::Pass);
        }
        if self.next >= events.len() {
            return Ok(Reach::End);
        }
        let end = (self.next + self.chunk).min(events.len());
        if self.recheck {
            partitioner.check(&EventRange::new(events, self.next, end)).map_err(|reason| match reason {
                InputError::WasInterrupted | InputError::Finished => reason,
                reason => InputError::Changed { reason: Box::new(reason.shifted(self.next)) },
            })?;
        }
        let span = self.windows.saturating_mul(partitioner.idle_window());
        let first = events.t(self.next);
        if let Some(tick) = partitioner.next_tick() {
            // i128: a span past 2^62 from a tick near the time limit must not wrap.
            // A tick that waits for its successor (a count of events) needs that known too.
            let reach = span.saturating_add(partitioner.lookahead());
            if i128::from(first) - i128::from(tick) > i128::from(reach) {
                return Ok(Reach::Advance(tick + reach));
            }
        }
        let limit = first.saturating_add(span);
        let stop = if events.t(end - 1) < limit { end } else { events.lower_bound(self.next, end, limit) };
        Ok(Reach::Accept(self.next..stop.max(self.next + 1)))
    }

    /// Runs the step [`Steps::reach`] found (see [`Steps::step`]).
    pub(crate) fn take(
        &mut self,
        partitioner: &mut Partitioner,
        events: &impl EventSource,
        reach: Reach,
        mut visit: impl FnMut(&Tick<'_>),
    ) -> Result<bool, InputError> {
        match reach {
            Reach::Done => return Ok(false),
            Reach::Pass => {
                partitioner.accept(&EventRange::new(events, self.next, events.len()), &mut visit)?;
                self.next = events.len();
                return self.take(partitioner, events, Reach::End, visit);
            }
            // A checked stream is not finished before its flush: only an interrupt stops it.
            Reach::End => {
                if self.ends {
                    partitioner.flush_with(visit)?;
                }
                self.flushed = true;
                return Ok(self.ends);
            }
            Reach::Advance(t) => partitioner.advance_with(t, visit)?,
            Reach::Accept(piece) => {
                partitioner.check_growth(piece.len())?;
                partitioner.accept(&EventRange::new(events, piece.start, piece.end), visit)?;
                self.next = piece.end;
            }
        }
        Ok(true)
    }
}

/// The next step of [`Steps`]: nothing (flushed), the rest passed over (past the horizon),
/// the end of the events (the flush of a recording), a watermark across a pause, or the
/// events of a piece.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Reach {
    Done,
    Pass,
    End,
    Advance(i64),
    Accept(std::ops::Range<usize>),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{config, Scene};

    /// A recording whose arrays change between two steps (Python code runs there) is refused
    /// at the next piece, naming the changed event's position in the recording.
    #[test]
    fn a_recording_changed_between_steps_is_refused_at_its_next_piece() {
        let scene = Scene::new(300_000, false);
        let mut changed = Scene::new(300_000, false);
        let at = scene.len() / 2;
        changed.x[at..].fill(1_000);
        let (events, later) = (scene.view(0..scene.len()), changed.view(0..changed.len()));
        let mut partitioner = Partitioner::new(config(), None).unwrap();
        let mut steps = Steps::new(&partitioner, &events, 1_000).unwrap();
        let refused = loop {
            let view = if steps.position() >= at - 1_000 { &later } else { &events };
            match steps.step(&mut partitioner, view, |_| ()) {
                Ok(true) => continue,
                other => break other,
            }
        };
        let Err(InputError::Changed { reason }) = refused else { panic!("{refused:?}") };
        assert!(matches!(*reason, InputError::OutOfSensor { index, .. } if index == at), "{reason:?}");
    }
}
