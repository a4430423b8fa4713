//! Frames of a live stream: each completed window rendered as it comes.

use super::*;
use crate::EventRange;

/// Frames of a live stream: push chunks of events, get the frames of the windows they
/// complete (or, with `at`, of the requested times they settle), with no per-window objects.
///
/// ```
/// use astw_core::{Config, EventsView, FrameStream, Representation};
/// let mut stream = FrameStream::new(Config::new(8, 8).unwrap(), None, Representation::Binary, None).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// let frames = stream.push::<f32>(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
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

/// What a stream call returns: frames in order, `frame_len` cells each.
impl<C: Cell> Frames<C> {
    pub(super) fn empty(frame_len: usize) -> Self {
        Frames { t_end: Vec::new(), data: Vec::new(), frame_len, lookback: Vec::new() }
    }

    /// Room for `frames` frames reserved up front (address space, not yet touched): the output
    /// then never moves while it grows, and a call whose frames could never fit is refused
    /// before it changes anything, where growing the output would abort the process.
    pub(super) fn with_room(frame_len: usize, frames: usize) -> Result<Self, FramesError> {
        let mut out = Self::empty(frame_len);
        out.reserve(frames)?;
        Ok(out)
    }

    /// Room for `frames` more frames (see [`Frames::with_room`]).
    pub(super) fn reserve(&mut self, frames: usize) -> Result<(), FramesError> {
        let cells = frames.checked_mul(self.frame_len);
        if cells.is_none_or(|cells| self.data.try_reserve_exact(cells).is_err()) {
            let frame_bytes = self.frame_len * size_of::<C>();
            return Err(FramesError::Representation(RepresentationError::TooLarge { frames, frame_bytes }));
        }
        Ok(())
    }
}

/// Frames rendered into memory the caller owns, `capacity` frames of `frame_len` cells,
/// filled from the first: a NumPy array or pinned tensor given as `out=`, or one buffer of a
/// stream's ring. Each slot is cleared before its frame is rendered: whole, unless `wrote`
/// says which patches the slot's last frame wrote (astw's own reused buffers), so that
/// clearing costs what that frame wrote.
///
/// ```
/// use astw_core::{Config, EventsView, FrameSlots, FrameStream, Representation};
/// let mut stream = FrameStream::new(Config::new(8, 8).unwrap(), None, Representation::Count, None).unwrap();
/// let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
/// // Room for 8 frames (a chunk spanning 5 ms completes at most one per dt_min = 1 ms, and
/// // one more), holding anything.
/// let mut out = vec![7i16; 8 * 2 * 8 * 8];
/// let mut slots = FrameSlots::new(&mut out, stream.frame_len(), None);
/// stream.push_into(&EventsView::from_slices(&x, &y, &t, &p), &mut slots).unwrap();
/// assert_eq!((slots.filled(), slots.t_end.clone()), (1, vec![1_000]));
/// assert_eq!(out[..2 * 64].iter().map(|&c| i32::from(c)).sum::<i32>(), 1);
/// ```
#[derive(Debug)]
pub struct FrameSlots<'a, C> {
    data: &'a mut [C],
    frame_len: usize,
    filled: usize,
    pub t_end: Vec<i64>,
    /// Each frame's lookback grid `(gy, gx)`, row-major.
    pub lookback: Vec<i64>,
    wrote: Option<&'a mut Vec<Vec<u32>>>,
}

impl<'a, C: Cell> FrameSlots<'a, C> {
    /// Slots over `data` (a whole number of frames); `wrote`: per slot, the patches its last
    /// frame wrote, kept here from call to call, slots past its length zeroed memory never
    /// written (`None`: the memory is the caller's and may hold anything).
    pub fn new(data: &'a mut [C], frame_len: usize, wrote: Option<&'a mut Vec<Vec<u32>>>) -> Self {
        assert!(frame_len > 0 && data.len().is_multiple_of(frame_len), "a whole number of frames");
        FrameSlots { data, frame_len, filled: 0, t_end: Vec::new(), lookback: Vec::new(), wrote }
    }

    pub fn capacity(&self) -> usize {
        self.data.len() / self.frame_len
    }

    /// Frames written so far.
    pub fn filled(&self) -> usize {
        self.filled
    }

    /// Clears the `count` slots from the next one on.
    fn clear(&mut self, renderer: &Renderer, count: usize) {
        let (len, first) = (self.frame_len, self.filled);
        for slot in first..first + count {
            let frame = &mut self.data[slot * len..(slot + 1) * len];
            match self.wrote.as_deref_mut() {
                Some(wrote) => {
                    // A slot past the lists was never written: zeroed memory.
                    wrote.resize_with(wrote.len().max(slot + 1), Vec::new);
                    renderer.clear(frame, &wrote[slot]);
                    wrote[slot].clear();
                }
                None => frame.fill(C::default()),
            }
        }
    }

    /// `count` empty frames ending at `t_end`, of zero lookbacks over `patches` patches:
    /// requested times before the first tick (see [`early`]).
    fn empty(&mut self, renderer: &Renderer, t_end: i64, count: usize, patches: usize) {
        self.clear(renderer, count);
        self.filled += count;
        self.t_end.extend(std::iter::repeat_n(t_end, count));
        self.lookback.resize(self.lookback.len() + count * patches, 0);
    }

    /// Renders `tick` into the next slot (cleared first) and copies it into `repeats - 1`
    /// more.
    fn render(&mut self, renderer: &mut Renderer, tick: &Tick<'_>, repeats: usize) {
        let (len, first) = (self.frame_len, self.filled);
        self.clear(renderer, repeats);
        let (before, rest) = self.data.split_at_mut((first + 1) * len);
        let frame = &mut before[first * len..];
        match self.wrote.as_deref_mut() {
            Some(wrote) => {
                let noted = &mut wrote[first];
                renderer.render_noting(&tick.selection, frame, |patch| noted.push(patch));
                for slot in first + 1..first + repeats {
                    wrote[slot] = wrote[first].clone();
                }
            }
            None => renderer.render(&tick.selection, frame),
        }
        for copy in rest.chunks_exact_mut(len).take(repeats - 1) {
            copy.copy_from_slice(frame);
        }
        self.filled += repeats;
        self.t_end.extend(std::iter::repeat_n(tick.t_end, repeats));
        for _ in 0..repeats {
            self.lookback.extend_from_slice(tick.lookback);
        }
    }
}

impl FrameStream {
    pub fn new(
        config: Config,
        t0: Option<i64>,
        representation: Representation,
        at: Option<Vec<i64>>,
    ) -> Result<Self, FramesError> {
        Self::with_threads(config, t0, representation, at, (1, FrameDtype::Float32))
    }

    /// [`FrameStream::new`] whose partitioner works its buckets on `threads` threads (0: one
    /// per core; see [`Partitioner::with_threads`]), refused where one frame of `dtype` could
    /// not be allocated; the frames render on the calling thread.
    pub fn with_threads(
        config: Config,
        t0: Option<i64>,
        representation: Representation,
        at: Option<Vec<i64>>,
        (threads, dtype): (usize, FrameDtype),
    ) -> Result<Self, FramesError> {
        if let Some(times) = &at {
            if let Some(position) = times.windows(2).position(|pair| pair[1] < pair[0]) {
                return Err(FramesError::Unsorted { position: position + 1, time: times[position + 1] });
            }
        }
        // A stream that could not hold even one frame is refused at once.
        let sensor = (config.width, config.height, config.patch_size);
        let renderer = renderer_for(representation, sensor, Some(dtype.size()))?;
        let dt_min = config.dt_min;
        let mut partitioner = Partitioner::with_threads(config, t0, threads)?;
        // Past the last requested time no window is ever rendered.
        if let Some(&last) = at.as_ref().and_then(|times| times.last()) {
            partitioner.stop_after(last);
        }
        let stream = FrameStream { partitioner, renderer, at, answered: 0, dt_min };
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

    /// [`FrameStream::check_first_tick`] before the first tick, from the clock's start (or
    /// `events`' first time, for a clock that starts with them).
    fn check_first_tick_of(&self, events: &impl EventSource) -> Result<(), FramesError> {
        match (self.partitioner.next_tick(), events.is_empty()) {
            (None, false) => self.check_first_tick(self.partitioner.clock_start().unwrap_or(events.t(0))),
            _ => Ok(()),
        }
    }

    /// A requested time before `start + dt_min` can never be answered.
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
    pub(super) fn check_room_until<C: Cell>(&self, t: i64, first: Option<i64>) -> Result<(), FramesError> {
        let frames = self.frames_of(self.partitioner.fewest_windows_until(t, first), t);
        Ok(check_room(frames, self.frame_len() * size_of::<C>())?)
    }

    /// The frames a call completing `windows` windows up to `t` returns: one per window, or
    /// with `at` the requested times it may answer, all those below the last emitted tick's
    /// successor, at most `dt_max` past `t` (a call answering fewer is counted as answering
    /// those too: the times within one `dt_max` all take one tick's frame).
    fn frames_of(&self, windows: usize, t: i64) -> usize {
        match &self.at {
            None => windows,
            Some(times) if windows > 0 => {
                let reach = t.saturating_add(self.partitioner.config().dt_max);
                times[self.answered..].partition_point(|&time| time < reach)
            }
            Some(_) => 0,
        }
    }

    /// The most frames a call completing the ticks up to `t` can return: a window every
    /// `dt_min` from the next tick on (with `at`, the requested times it may answer); for a
    /// chunk (`first`: its first event's time, if the clock has not started; `events`: its
    /// length).
    pub fn most_frames_until(&self, t: i64, first: Option<i64>, events: usize) -> usize {
        self.frames_of(self.partitioner.most_windows_until(t, first, events), t)
    }

    /// The frames a push of the checked `events` returns at most: the bound of
    /// [`FrameStream::most_frames_until`] where it `fits`, else the frames the push really
    /// returns, counted on a dry run of the push. The bound is loose across a pause
    /// (a window per `dt_min`, where the windows of an empty stretch grow to `dt_max`), and a
    /// live camera that saw nothing for a minute must not be refused for it.
    fn frames_of_push(&self, events: &impl EventSource, fits: impl Fn(usize) -> bool) -> usize {
        if events.is_empty() {
            return 0;
        }
        let last = events.t(events.len() - 1);
        match self.most_frames_until(last, Some(events.t(0)), events.len()) {
            most if fits(most) => most,
            most => self.counted(|count| self.partitioner.dry_push(events, count)).unwrap_or(most),
        }
    }

    /// [`FrameStream::frames_of_push`] for [`FrameStream::advance`] to `t`.
    fn frames_of_advance(&self, t: i64, fits: impl Fn(usize) -> bool) -> usize {
        match self.most_frames_until(t, None, 0) {
            most if fits(most) => most,
            most => self.counted(|count| self.partitioner.dry_advance(t, count)).unwrap_or(most),
        }
    }

    /// The frames the ticks of a dry run (`run`, calling its visitor on each) would give, if
    /// it could run.
    fn counted(&self, run: impl FnOnce(&mut dyn FnMut(&Tick<'_>)) -> bool) -> Option<usize> {
        let (at, mut answered, mut frames) = (self.at.as_deref(), self.answered, 0);
        run(&mut |tick| frames += early(at, &mut answered, tick) + repeats(at, &mut answered, tick)).then_some(frames)
    }

    /// Whether a call's frames of cell `C` could be allocated (float32, the widest, where
    /// the cell is not known yet).
    fn allocatable<C: Cell>(&self) -> impl Fn(usize) -> bool {
        let frame_bytes = self.frame_len() * size_of::<C>();
        move |frames| check_room(frames, frame_bytes).is_ok()
    }

    /// Appends a chunk; returns the frames it completes. A refused chunk changes nothing,
    /// nor does one whose frames could not all be held at once: push it in
    /// [`FrameStream::batches`] instead.
    pub fn push<C: Cell>(&mut self, events: &impl EventSource) -> Result<Frames<C>, FramesError> {
        self.partitioner.check(events)?;
        self.check_first_tick_of(events)?;
        let mut out = Frames::empty(self.frame_len());
        if !events.is_empty() {
            let (first, last) = (events.t(0), events.t(events.len() - 1));
            self.check_room_until::<C>(last, Some(first))?;
            out = Frames::with_room(self.frame_len(), self.frames_of_push(events, self.allocatable::<C>()))?;
            self.partitioner.check_growth(events.len())?;
        }
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        // Checked above: taken in without a second pass.
        self.partitioner.accept(events, |tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }

    /// Checks a chunk as [`FrameStream::push`] would and prepares to push it in steps of at
    /// most `max_bytes` of frames of `dtype` each ([`FrameStream::next_batch`]): a chunk may
    /// complete any number of windows (a hot pixel at short windows), and a batch at a time
    /// keeps memory bounded by the budget. A refused chunk changes nothing.
    pub fn batches(
        &self,
        events: &impl EventSource,
        max_bytes: usize,
        dtype: FrameDtype,
    ) -> Result<Steps, FramesError> {
        self.partitioner.check(events)?;
        self.check_first_tick_of(events)?;
        // Each step completes at most 2 * windows + 1 windows (see `Steps`).
        let frame_bytes = self.frame_len() * dtype.size();
        let windows = (max_bytes / frame_bytes.max(1)).saturating_sub(1) / 2;
        Ok(Steps::live(&self.partitioner, i64::try_from(windows).unwrap_or(i64::MAX)))
    }

    /// The frames of the next steps of a chunk prepared by [`FrameStream::batches`] (`events`
    /// the same chunk) up to the first that completes any (each step completes at most the
    /// budget's, or three windows), or `None` once the chunk is in: no batch is empty. A step
    /// whose frames could not be allocated is refused before it runs, the stream unchanged.
    pub fn next_batch<C: Cell>(
        &mut self,
        steps: &mut Steps,
        events: &impl EventSource,
    ) -> Result<Option<Frames<C>>, FramesError> {
        let mut out = Frames::empty(self.frame_len());
        while out.t_end.is_empty() {
            // A step completes a few windows at most, but with `at` they may answer many
            // times, and a frame may be larger than the budget: its room is found first.
            let reach = steps.reach(&self.partitioner, events)?;
            let frames = match &reach {
                Reach::Advance(t) => self.frames_of_advance(*t, self.allocatable::<C>()),
                Reach::Accept(piece) => {
                    self.frames_of_push(&EventRange::new(events, piece.start, piece.end), self.allocatable::<C>())
                }
                Reach::Done | Reach::Pass | Reach::End => 0,
            };
            out.reserve(frames)?;
            let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
            let stepped = steps.take(&mut self.partitioner, events, reach, |tick| {
                collect(renderer, at.as_deref(), answered, tick, &mut out)
            })?;
            if !stepped {
                return Ok(None);
            }
        }
        Ok(Some(out))
    }

    /// Declares that no event earlier than `t` will come; returns the frames that completes.
    pub fn advance<C: Cell>(&mut self, t: i64) -> Result<Frames<C>, FramesError> {
        self.partitioner.usable()?;
        self.check_room_until::<C>(t, None)?;
        let mut out = Frames::with_room(self.frame_len(), self.frames_of_advance(t, self.allocatable::<C>()))?;
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.advance_with(t, |tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }

    /// Ends the stream: the remaining frames (every requested time left takes the last window).
    pub fn flush<C: Cell>(&mut self) -> Result<Frames<C>, FramesError> {
        if let Some(times) = &self.at {
            check_room(times.len() - self.answered, self.frame_len() * size_of::<C>())?;
        }
        let mut out = Frames::empty(self.frame_len());
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.flush_with(|tick| collect(renderer, at.as_deref(), answered, tick, &mut out))?;
        Ok(out)
    }

    /// [`FrameStream::push`] into `out`, refused unchanged when the chunk may complete more
    /// frames than `out` has room for.
    pub fn push_into<C: Cell>(
        &mut self,
        events: &impl EventSource,
        out: &mut FrameSlots<'_, C>,
    ) -> Result<(), FramesError> {
        self.partitioner.check(events)?;
        self.check_first_tick_of(events)?;
        self.check_slots(out, |room| self.frames_of_push(events, |frames| frames <= room))?;
        self.partitioner.check_growth(events.len())?;
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.accept(events, |tick| collect_into(renderer, at.as_deref(), answered, tick, out))?;
        Ok(())
    }

    /// The most frames a push of `events` may complete (the room `out=` needs), once the
    /// chunk is checked as [`FrameStream::push`] checks it: a frame per `dt_min`, or where
    /// those could not be allocated (after a long pause), the frames it completes.
    pub fn most_frames_of_push(&self, events: &impl EventSource) -> Result<usize, FramesError> {
        self.partitioner.check(events)?;
        self.check_first_tick_of(events)?;
        Ok(self.frames_of_push(events, self.allocatable::<f32>()))
    }

    /// [`FrameStream::most_frames_of_push`] for [`FrameStream::advance`] to `t`.
    pub fn most_frames_of_advance(&self, t: i64) -> usize {
        self.frames_of_advance(t, self.allocatable::<f32>())
    }

    /// [`FrameStream::advance`] into `out` (see [`FrameStream::push_into`]).
    pub fn advance_into<C: Cell>(&mut self, t: i64, out: &mut FrameSlots<'_, C>) -> Result<(), FramesError> {
        self.partitioner.usable()?;
        self.check_slots(out, |room| self.frames_of_advance(t, |frames| frames <= room))?;
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.advance_with(t, |tick| collect_into(renderer, at.as_deref(), answered, tick, out))?;
        Ok(())
    }

    /// [`FrameStream::flush`] into `out` (see [`FrameStream::push_into`]).
    pub fn flush_into<C: Cell>(&mut self, out: &mut FrameSlots<'_, C>) -> Result<(), FramesError> {
        self.partitioner.usable()?;
        self.check_slots(out, |_| self.most_frames_of_flush())?;
        let (renderer, at, answered) = (&mut self.renderer, &self.at, &mut self.answered);
        self.partitioner.flush_with(|tick| collect_into(renderer, at.as_deref(), answered, tick, out))?;
        Ok(())
    }

    /// The most frames [`FrameStream::flush`] may return: the requested times left, or the
    /// ticks up to the last event and the one past it.
    pub fn most_frames_of_flush(&self) -> usize {
        match (&self.at, self.partitioner.last_event()) {
            (Some(times), _) => times.len() - self.answered,
            (None, Some(last)) => self.partitioner.most_windows_until(last, None, 0) + 1,
            (None, None) => 0,
        }
    }

    /// Refuses a call into `out` whose frames (`most`, given the room left in `out`) do not fit.
    fn check_slots<C: Cell>(
        &self,
        out: &FrameSlots<'_, C>,
        most: impl FnOnce(usize) -> usize,
    ) -> Result<(), FramesError> {
        let capacity = out.capacity() - out.filled();
        let most = most(capacity);
        match most > capacity {
            true => Err(FramesError::OutTooSmall { capacity, most }),
            false => Ok(()),
        }
    }
}

/// How many requested times [`before_first_tick`] `tick`.
fn early(at: Option<&[i64]>, answered: &mut usize, tick: &Tick<'_>) -> usize {
    at.map_or(0, |times| before_first_tick(tick, answered, times.len(), |i| times[i]).len())
}

/// How many frames `tick` gives: one for every requested time it answers (one, without `at`).
fn repeats(at: Option<&[i64]>, answered: &mut usize, tick: &Tick<'_>) -> usize {
    match at {
        None => 1,
        Some(times) => {
            let first = *answered;
            while *answered < times.len() && (tick.last || times[*answered] < tick.t_next) {
                *answered += 1;
            }
            *answered - first
        }
    }
}

/// Renders `tick` into `out` once for every requested time it answers (once, without `at`).
pub(super) fn collect<C: Cell>(
    renderer: &mut Renderer,
    at: Option<&[i64]>,
    answered: &mut usize,
    tick: &Tick<'_>,
    out: &mut Frames<C>,
) {
    let early = early(at, answered, tick);
    if early > 0 {
        out.data.resize(out.data.len() + early * out.frame_len, C::default());
        out.t_end.extend(std::iter::repeat_n(tick.t_prev, early));
        out.lookback.resize(out.lookback.len() + early * tick.lookback.len(), 0);
    }
    let repeats = repeats(at, answered, tick);
    if repeats == 0 {
        return;
    }
    let len = out.frame_len;
    let start = out.data.len();
    out.data.resize(start + len, C::default());
    renderer.render(&tick.selection, &mut out.data[start..]);
    for _ in 1..repeats {
        out.data.extend_from_within(start..start + len);
    }
    out.t_end.extend(std::iter::repeat_n(tick.t_end, repeats));
    for _ in 0..repeats {
        out.lookback.extend_from_slice(tick.lookback);
    }
}

/// [`collect`] into slots the caller owns.
fn collect_into<C: Cell>(
    renderer: &mut Renderer,
    at: Option<&[i64]>,
    answered: &mut usize,
    tick: &Tick<'_>,
    out: &mut FrameSlots<'_, C>,
) {
    let early = early(at, answered, tick);
    if early > 0 {
        out.empty(renderer, tick.t_prev, early, tick.lookback.len());
    }
    let repeats = repeats(at, answered, tick);
    if repeats > 0 {
        out.render(renderer, tick, repeats);
    }
}
