//! Frames of a live stream: each completed window rendered as it comes.

use super::*;

/// Frames of a live stream: push chunks of events, get the frames of the windows they
/// complete (or, with `at`, of the requested times they settle), with no per-window objects.
///
/// ```
/// use astw_core::{Config, EventsView, FrameStream, Representation};
/// let mut stream = FrameStream::new(Config::new(8, 8).unwrap(), None, Representation::Binary, None).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let frames = stream.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
/// assert_eq!(frames.t_end, vec![1_000]);
/// assert_eq!(frames.data.iter().sum::<f32>(), 1.0); // the event at t = 0, at pixel (1, 1)
/// ```
#[derive(Debug)]
pub struct FrameStream {
    pub(super) partitioner: Partitioner,
    pub(super) renderer: Renderer,
    /// Requested times, non-decreasing, and how many are answered.
    pub(super) at: Option<Vec<i64>>,
    pub(super) answered: usize,
    pub(super) dt_min: i64,
}

/// What a stream call returns: frames in order, `frame_len` floats each.
impl Frames {
    pub(super) fn empty(frame_len: usize) -> Self {
        Frames { t_end: Vec::new(), data: Vec::new(), frame_len, lookback: Vec::new() }
    }

    /// Room for `frames` frames reserved up front (address space, not yet touched): the output
    /// then never moves while it grows, and a call whose frames could never fit is refused
    /// before it changes anything, where growing the output would abort the process.
    pub(super) fn with_room(frame_len: usize, frames: usize) -> Result<Self, FramesError> {
        let mut out = Self::empty(frame_len);
        let floats = frames.checked_mul(frame_len);
        if floats.is_none_or(|floats| out.data.try_reserve_exact(floats).is_err()) {
            let frame_bytes = frame_len * size_of::<f32>();
            return Err(FramesError::Representation(RepresentationError::TooLarge { frames, frame_bytes }));
        }
        Ok(out)
    }
}

impl FrameStream {
    pub fn new(
        config: Config,
        t0: Option<i64>,
        representation: Representation,
        at: Option<Vec<i64>>,
    ) -> Result<Self, FramesError> {
        if let Some(times) = &at {
            if let Some(position) = times.windows(2).position(|pair| pair[1] < pair[0]) {
                return Err(FramesError::Unsorted { position: position + 1, time: times[position + 1] });
            }
        }
        // A stream that could not hold even one frame is refused at once.
        let renderer = renderer_for(representation, config.width, config.height, config.patch_size)?;
        let dt_min = config.dt_min;
        let stream = FrameStream { partitioner: Partitioner::new(config, t0)?, renderer, at, answered: 0, dt_min };
        if let Some(start) = t0 {
            stream.check_first_tick(start)?;
        }
        Ok(stream)
    }

    pub fn partitioner(&self) -> &Partitioner {
        &self.partitioner
    }

    /// Floats in one frame.
    pub fn frame_len(&self) -> usize {
        self.renderer.frame_len()
    }

    /// A requested time before the first tick can never be answered.
    pub(super) fn check_first_tick(&self, start: i64) -> Result<(), FramesError> {
        let first = start + self.dt_min;
        match self.at.as_deref().and_then(|times| times.first()) {
            Some(&time) if time < first => Err(FramesError::BeforeFirstTick { time, position: 0, first }),
            _ => Ok(()),
        }
    }

    /// Refuses, unchanged, a call that completes the windows up to `t` when their frames
    /// could not be allocated (without `at`: at least one per `dt_max` from the next tick on;
    /// `first`: the first event's time, if the clock has not started). After a long pause,
    /// advance in steps first.
    pub(super) fn check_room_until(&self, t: i64, first: Option<i64>) -> Result<(), FramesError> {
        let windows = self.partitioner.fewest_windows_until(t, first);
        let frames = match &self.at {
            None => windows,
            // The call answers the requested times below the last emitted tick's successor,
            // at most `dt_max` past `t`: all of those are counted (a call answering fewer may
            // be refused too; the times within one `dt_max` all take one tick's frame).
            Some(times) if windows > 0 => {
                let reach = t.saturating_add(self.partitioner.config().dt_max);
                times[self.answered..].partition_point(|&time| time < reach)
            }
            Some(_) => 0,
        };
        Ok(check_room(frames, self.frame_len() * size_of::<f32>())?)
    }

    /// The most frames a call completing the ticks up to `t` can return: a window every
    /// `dt_min` from the next tick on (with `at`, the requested times it may answer).
    pub(super) fn most_frames_until(&self, t: i64, first: Option<i64>, events: usize) -> usize {
        let windows = self.partitioner.most_windows_until(t, first, events);
        match &self.at {
            None => windows,
            Some(times) if windows > 0 => {
                let reach = t.saturating_add(self.partitioner.config().dt_max);
                times[self.answered..].partition_point(|&time| time < reach)
            }
            Some(_) => 0,
        }
    }

    /// Appends a chunk; returns the frames it completes. A refused chunk changes nothing,
    /// nor does one whose frames could not all be held at once: push it in
    /// [`FrameStream::batches`] instead.
    pub fn push(&mut self, events: &impl EventSource) -> Result<Frames, FramesError> {
        self.partitioner.check(events)?;
        if self.partitioner.next_tick().is_none() && !events.is_empty() {
            self.check_first_tick(events.t(0))?;
        }
        let mut out = Frames::empty(self.frame_len());
        if !events.is_empty() {
            let (first, last) = (events.t(0), events.t(events.len() - 1));
            self.check_room_until(last, Some(first))?;
            out = Frames::with_room(self.frame_len(), self.most_frames_until(last, Some(first), events.len()))?;
        }
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.push_with(events, |tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }

    /// Checks a chunk as [`FrameStream::push`] would and prepares to push it in steps of at
    /// most `max_bytes` of frames each ([`FrameStream::next_batch`]): a chunk may complete any
    /// number of windows (a hot pixel at short windows), and a batch at a time keeps memory
    /// bounded by the budget. A refused chunk changes nothing.
    pub fn batches(&self, events: &impl EventSource, max_bytes: usize) -> Result<Steps, FramesError> {
        self.partitioner.check(events)?;
        if self.partitioner.next_tick().is_none() && !events.is_empty() {
            self.check_first_tick(events.t(0))?;
        }
        // Each step completes at most 2 * windows + 1 windows (see `Steps`).
        let frame_bytes = self.frame_len() * size_of::<f32>();
        let windows = (max_bytes / frame_bytes.max(1)).saturating_sub(1) / 2;
        Ok(Steps::live(&self.partitioner, i64::try_from(windows).unwrap_or(i64::MAX)))
    }

    /// The frames of the next step of a chunk prepared by [`FrameStream::batches`] (`events`
    /// the same chunk), or `None` once the chunk is in.
    pub fn next_batch(&mut self, steps: &mut Steps, events: &impl EventSource) -> Option<Frames> {
        let mut out = Frames::empty(self.frame_len());
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        let stepped = steps
            .step(&mut self.partitioner, events, |tick| collect(renderer, at.as_deref(), answered, tick, &mut out));
        stepped.then_some(out)
    }

    /// Declares that no event earlier than `t` will come; returns the frames that completes.
    pub fn advance(&mut self, t: i64) -> Result<Frames, FramesError> {
        if self.partitioner.is_finished() {
            return Err(InputError::Finished.into());
        }
        self.check_room_until(t, None)?;
        let mut out = Frames::with_room(self.frame_len(), self.most_frames_until(t, None, 0))?;
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.advance_with(t, |tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }

    /// Ends the stream: the remaining frames (every requested time left takes the last window).
    pub fn flush(&mut self) -> Result<Frames, FramesError> {
        if let Some(times) = &self.at {
            check_room(times.len() - self.answered, self.frame_len() * size_of::<f32>())?;
        }
        let mut out = Frames::empty(self.frame_len());
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.flush_with(|tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }
}

/// Renders `tick` into `out` once for every requested time it answers (once, without `at`).
pub(super) fn collect(
    renderer: &mut Renderer,
    at: Option<&[i64]>,
    answered: &mut usize,
    tick: &Tick<'_>,
    out: &mut Frames,
) {
    let repeats = match at {
        None => 1,
        Some(times) => {
            let first = *answered;
            while *answered < times.len() && (tick.last || times[*answered] < tick.t_next) {
                *answered += 1;
            }
            *answered - first
        }
    };
    if repeats == 0 {
        return;
    }
    let len = out.frame_len;
    let start = out.data.len();
    out.data.resize(start + len, 0.0);
    renderer.render(&tick.selection, &mut out.data[start..]);
    for _ in 1..repeats {
        out.data.extend_from_within(start..start + len);
    }
    out.t_end.extend(std::iter::repeat_n(tick.t_end, repeats));
    for _ in 0..repeats {
        out.lookback.extend_from_slice(tick.lookback);
    }
}
