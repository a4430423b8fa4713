//! `astw.frames` (a whole recording), `astw.FrameStream` (a live stream) and
//! `astw.channels`: windows rendered into NumPy arrays.

use std::sync::Mutex;

use astw_core::{FrameDtype, FramePlan, Representation};
use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3, PyArrayDescr, PyArrayDyn, PyReadonlyArray1, PyUntypedArray};
use pyo3::exceptions::{PyMemoryError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::config::Config;
use crate::errors::{
    frames_error, histogram_error, input_error, integer, integer_as, optional_time, representation_error, threads,
};
use crate::events::{with_view, Events};
use crate::interrupt::detach;
use crate::out::{frame_dtype, on_slots, with_cell, AnyFrames, AnySlots, FramesOut, Slotted};
use crate::partition::refuse_pickling;
use crate::shared::lock;

/// A representation from Python arguments: `kind` a string, `bins` and `cutoff` integers,
/// their values checked by the core.
pub(crate) fn representation(
    kind: &Bound<'_, PyAny>,
    bins: Option<&Bound<'_, PyAny>>,
    cutoff: Option<&Bound<'_, PyAny>>,
    tau: Option<&Bound<'_, PyAny>>,
) -> PyResult<Representation> {
    let kind: String = kind.extract().map_err(|_| {
        let shown = kind.repr().map_or_else(|_| "?".to_string(), |repr| repr.to_string());
        PyTypeError::new_err(format!(
            "kind must be one of count, binary, time_surface, exp_time_surface, voxel, stacked_histogram; got {shown}"
        ))
    })?;
    let bins = bins.filter(|bins| !bins.is_none()).map(|bins| integer("bins", bins)).transpose()?;
    let cutoff = cutoff.filter(|cutoff| !cutoff.is_none()).map_or(Ok(10), |cutoff| integer("cutoff", cutoff))?;
    let tau = tau.filter(|tau| !tau.is_none()).map(|tau| integer("tau", tau)).transpose()?;
    Representation::parse(&kind, bins, cutoff, tau).map_err(representation_error)
}

/// The number of channels C of a representation's frames (see ``astw.channels``).
#[pyfunction]
#[pyo3(signature = (kind, *, bins=None, cutoff=None, tau=None))]
pub(crate) fn channels(
    kind: &Bound<'_, PyAny>,
    bins: Option<&Bound<'_, PyAny>>,
    cutoff: Option<&Bound<'_, PyAny>>,
    tau: Option<&Bound<'_, PyAny>>,
) -> PyResult<usize> {
    Ok(representation(kind, bins, cutoff, tau)?.channels())
}

/// The element type asked for: a NumPy dtype or its name; None is float32.
pub(crate) fn dtype(value: Option<&Bound<'_, PyAny>>) -> PyResult<FrameDtype> {
    let Some(value) = value.filter(|value| !value.is_none()) else { return Ok(FrameDtype::Float32) };
    let refused = |error: String| PyValueError::new_err(error);
    let name: String = match value.extract::<String>() {
        Ok(name) => name,
        Err(_) => value.py().import("numpy")?.getattr("dtype")?.call1((value,))?.getattr("name")?.extract()?,
    };
    FrameDtype::parse(&name).map_err(|error| refused(error.to_string()))
}

/// Frames of a whole recording (see ``astw.frames``): planned with the GIL released, the
/// output made by NumPy (whose allocator asks the kernel for huge pages, and whose failure
/// raises ``MemoryError``) or given as ``out=``, then rendered into it in its own element
/// type with the GIL released again.
#[pyfunction]
#[pyo3(signature = (events, config, kind, *, bins=None, cutoff=None, t0=None, at=None, threads=None, dtype=None, tau=None, out=None))]
#[allow(clippy::too_many_arguments)] // the keywords of astw.frames
pub(crate) fn frames<'py>(
    py: Python<'py>,
    events: Events<'py>,
    config: &Bound<'py, PyAny>,
    kind: &Bound<'py, PyAny>,
    bins: Option<&Bound<'py, PyAny>>,
    cutoff: Option<&Bound<'py, PyAny>>,
    t0: Option<&Bound<'py, PyAny>>,
    at: Option<PyReadonlyArray1<'py, i64>>,
    threads: Option<&Bound<'py, PyAny>>,
    dtype: Option<&Bound<'py, PyAny>>,
    tau: Option<&Bound<'py, PyAny>>,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<FramesOut<'py>> {
    let config = Config::of(config)?;
    let dtype = frame_dtype(dtype, out)?;
    let representation = representation(kind, bins, cutoff, tau)?;
    let t0 = optional_time("t0", t0)?;
    let threads = self::threads(threads)?;
    let at = at.as_ref().map(|times| times.as_slice()).transpose()?;
    let frame = (representation.channels(), config.height as usize, config.width as usize);
    with_view!(&events, |view| {
        let plan = detach(py, || {
            FramePlan::new(&config, t0, &view, representation, dtype, at, threads).map_err(frames_error)
        })?;
        let frames = plan.len();
        let (array, given) = match out {
            Some(out) => (crate::out::checked(out, frame, Some(frames))?, true),
            None => {
                let shape = (frames, frame.0, frame.1, frame.2);
                let zeros = py.import("numpy")?.getattr("zeros")?.call1((shape, dtype.name()))?;
                (zeros.cast_into::<PyUntypedArray>()?, false)
            }
        };
        let t_end = with_cell!(dtype, C => {
            let typed = array.cast::<PyArrayDyn<C>>()?;
            let mut writable = crate::out::borrow_for_writing(typed)?;
            let cells = &mut writable.as_slice_mut()?[..frames * plan.frame_len()];
            detach(py, || match given {
                true => plan.render_into(&view, cells),
                false => plan.render_into_zeroed(&view, cells),
            }.map_err(frames_error))?
        });
        let frames = match out {
            Some(out) => crate::out::written(out, &array, Some(frames))?,
            None => array.into_any(),
        };
        Ok((t_end.into_pyarray(py), frames))
    })
}

/// A stream's ring of reused output buffers (``ring=``): each call renders into the next,
/// cleared patch by patch from what its last frames wrote.
struct Ring {
    /// NumPy arrays `(capacity, C, H, W)`, made on first use and grown when a call needs more.
    buffers: Vec<Option<Py<PyUntypedArray>>>,
    capacity: Vec<usize>,
    /// Per buffer, per frame slot, the patches its last frame wrote.
    wrote: Vec<Vec<Vec<u32>>>,
    next: usize,
}

struct Live {
    stream: astw_core::FrameStream,
    /// The lookback grids of the frames the last call returned, `(k, gy, gx)` row-major.
    lookback: Vec<i64>,
    /// Counts the calls that change the stream: a batch iterator goes on only while no other
    /// call has come between (its chunk was checked against the stream as it was).
    generation: u64,
    ring: Option<Ring>,
}

/// Frames of a live stream (see ``astw.FrameStream``): the core's stream behind a mutex.
#[pyclass(module = "astw._astw", frozen, subclass, name = "FrameStream")]
pub(crate) struct FrameStream {
    live: Mutex<Live>,
    config: Py<Config>,
    representation: Representation,
    shape: (usize, usize, usize),
    grid: (usize, usize),
    dtype: FrameDtype,
    t0: Option<i64>,
}

/// How many frames a stream call may complete, asked of the stream before the call.
type Most<'a> = dyn Fn(&astw_core::FrameStream) -> Result<usize, astw_core::FramesError> + Sync + 'a;

impl FrameStream {
    /// Runs a stream call: into `out=` if given, else into the ring's next buffer if the stream
    /// has one, else into new arrays; the lookback grids of its frames are kept under the
    /// same lock. `fresh` makes new frames; `into` renders into slots, after `most` said how
    /// many the call may complete.
    fn call<'py>(
        &self,
        py: Python<'py>,
        out: Option<&Bound<'py, PyAny>>,
        most: &Most<'_>,
        fresh: impl FnOnce(&mut astw_core::FrameStream, FrameDtype) -> Result<AnyFrames, astw_core::FramesError> + Send,
        into: &(dyn Fn(&mut astw_core::FrameStream, &mut AnySlots<'_, '_>) -> Result<(), astw_core::FramesError>
              + Sync),
    ) -> PyResult<FramesOut<'py>> {
        let frame_len = self.shape.0 * self.shape.1 * self.shape.2;
        if let Some(out) = out {
            if frame_dtype(None, Some(out))? != self.dtype {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "out= must be {} like the stream's frames (dtype= of the FrameStream)",
                    self.dtype.name()
                )));
            }
            let array = crate::out::checked(out, self.shape, Some(0))?;
            let (filled, t_end) = with_cell!(self.dtype, C => {
                let typed = array.cast::<PyArrayDyn<C>>()?;
                let mut writable = crate::out::borrow_for_writing(typed)?;
                let cells = writable.as_slice_mut()?;
                detach(py, || {
                    let mut live = lock(&self.live)?;
                    live.generation += 1;
                    let mut slots = astw_core::FrameSlots::new(cells, frame_len, None);
                    into(&mut live.stream, &mut <C as Slotted>::slots(&mut slots)).map_err(frames_error)?;
                    live.lookback = std::mem::take(&mut slots.lookback);
                    Ok((slots.filled(), std::mem::take(&mut slots.t_end)))
                })?
            });
            return Ok((t_end.into_pyarray(py), crate::out::written(out, &array, Some(filled))?));
        }
        let ringed = py.detach(|| Ok::<_, PyErr>(lock(&self.live)?.ring.is_some()))?;
        if !ringed {
            let frames = detach(py, || {
                let mut live = lock(&self.live)?;
                live.generation += 1;
                let mut frames = fresh(&mut live.stream, self.dtype).map_err(frames_error)?;
                live.lookback = frames.take_lookback();
                Ok(frames)
            })?;
            return frames.arrays(py, self.shape);
        }
        let done: PyResult<(Vec<i64>, Py<PyAny>)> = detach(py, || {
            let mut live = lock(&self.live)?;
            live.generation += 1;
            // A slot's buffer is tried as it is: the call refuses one too small before it
            // changes anything (saying how many frames it needs), and only then is it made
            // anew, so a chunk is checked once unless its slot is new or grows.
            let ring = live.ring.as_ref().expect("a ring");
            let mut needed = match ring.buffers[ring.next] {
                None => Some(most(&live.stream).map_err(frames_error)?),
                Some(_) => None,
            };
            Python::attach(|py| loop {
                let Live { stream, ring, lookback, .. } = &mut *live;
                let ring = ring.as_mut().expect("a ring");
                let slot = ring.next;
                if let Some(needed) = needed.take() {
                    // New zeroed memory, nothing written in it yet; room to spare, so that a
                    // slightly longer chunk does not make it again, unless only the frames
                    // needed fit.
                    let needed = needed.max(ring.capacity[slot]).max(1);
                    let zeros = py.import("numpy")?.getattr("zeros")?;
                    let make = |frames: usize| {
                        zeros.call1(((frames, self.shape.0, self.shape.1, self.shape.2), self.dtype.name()))
                    };
                    ring.buffers[slot] = None; // the outgrown buffer is given back first
                    let memory = |error: &PyErr| error.is_instance_of::<PyMemoryError>(py);
                    let spare = needed.saturating_mul(2);
                    let (capacity, buffer) = make(spare)
                        .map(|buffer| (spare, buffer))
                        .or_else(|error| match memory(&error) {
                            true => make(needed).map(|buffer| (needed, buffer)),
                            false => Err(error),
                        })
                        .map_err(|error| match memory(&error) {
                            true => PyMemoryError::new_err(format!(
                                "the ring's buffer {slot} could not be allocated for the {needed} frames this call \
                                 may complete ({error}): take them a bounded batch at a time with \
                                 FrameStream.batches, keep fewer ring= buffers, or pass an out= of your own"
                            )),
                            false => error,
                        })?;
                    ring.buffers[slot] = Some(buffer.cast_into::<PyUntypedArray>()?.unbind());
                    ring.capacity[slot] = capacity;
                    ring.wrote[slot].clear();
                }
                let array = ring.buffers[slot].as_ref().expect("made above").bind(py).clone();
                let wrote = &mut ring.wrote[slot];
                let written = with_cell!(self.dtype, C => {
                    let typed = array.cast::<PyArrayDyn<C>>()?;
                    let mut writable = crate::out::borrow_for_writing(typed)?;
                    let cells = writable.as_slice_mut()?;
                    py.detach(|| {
                        let mut slots = astw_core::FrameSlots::new(cells, frame_len, Some(wrote));
                        into(stream, &mut <C as Slotted>::slots(&mut slots))?;
                        *lookback = std::mem::take(&mut slots.lookback);
                        Ok((slots.filled(), std::mem::take(&mut slots.t_end)))
                    })
                });
                let (filled, t_end) = match written {
                    Err(astw_core::FramesError::OutTooSmall { most, .. }) => {
                        needed = Some(most);
                        continue;
                    }
                    written => written.map_err(frames_error)?,
                };
                // A refused call leaves the ring where it was.
                ring.next = (slot + 1) % ring.buffers.len();
                return Ok((t_end, crate::out::first(array.as_any(), filled)?.unbind()));
            })
        });
        let (t_end, frames) = done?;
        Ok((t_end.into_pyarray(py), frames.into_bound(py)))
    }
}

#[pymethods]
impl FrameStream {
    #[new]
    #[pyo3(signature = (config, kind, *, bins=None, cutoff=None, t0=None, at=None, dtype=None, tau=None, ring=None, threads=None))]
    #[allow(clippy::too_many_arguments)] // the keywords of astw.FrameStream
    fn new(
        py: Python<'_>,
        config: &Bound<'_, PyAny>,
        kind: &Bound<'_, PyAny>,
        bins: Option<&Bound<'_, PyAny>>,
        cutoff: Option<&Bound<'_, PyAny>>,
        t0: Option<&Bound<'_, PyAny>>,
        at: Option<PyReadonlyArray1<'_, i64>>,
        dtype: Option<&Bound<'_, PyAny>>,
        tau: Option<&Bound<'_, PyAny>>,
        ring: Option<&Bound<'_, PyAny>>,
        threads: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let core = Config::of(config)?;
        let threads = self::threads(threads)?;
        let dtype = self::dtype(dtype)?;
        let representation = representation(kind, bins, cutoff, tau)?;
        let t0 = optional_time("t0", t0)?;
        let ring = ring
            .filter(|ring| !ring.is_none())
            .map(|ring| {
                let size = integer("ring", ring)?;
                match usize::try_from(size) {
                    Ok(size @ 1..=1024) => Ok(Ring {
                        buffers: (0..size).map(|_| None).collect(),
                        capacity: vec![0; size],
                        wrote: vec![Vec::new(); size],
                        next: 0,
                    }),
                    _ => Err(pyo3::exceptions::PyValueError::new_err(format!(
                        "ring must be a number of buffers from 1 to 1024 (or None for new arrays each call), got {size}"
                    ))),
                }
            })
            .transpose()?;
        let shape = (representation.channels(), core.height as usize, core.width as usize);
        let grid = core.grid_shape();
        let at = at.map(|times| times.as_array().to_vec());
        let stream = astw_core::FrameStream::with_threads(core.clone(), t0, representation, at, (threads, dtype))
            .map_err(frames_error)?;
        Ok(FrameStream {
            live: Mutex::new(Live { stream, lookback: Vec::new(), generation: 0, ring }),
            config: Py::new(py, Config { inner: core })?,
            representation,
            shape,
            grid,
            dtype,
            t0,
        })
    }

    /// Appends a chunk (as ``astw._events.prepare`` lays it out); returns the frames it
    /// completes, into ``out`` if given. A refused chunk changes nothing.
    #[pyo3(signature = (events, out=None))]
    fn push<'py>(
        &self,
        py: Python<'py>,
        events: Events<'py>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<FramesOut<'py>> {
        with_view!(&events, |view| {
            let most = |stream: &astw_core::FrameStream| stream.most_frames_of_push(&view);
            let fresh = |stream: &mut astw_core::FrameStream, dtype| with_cell!(dtype, C => stream.push::<C>(&view).map(C::frames));
            let into = |stream: &mut astw_core::FrameStream, slots: &mut AnySlots<'_, '_>| on_slots!(slots, slots => stream.push_into(&view, slots));
            self.call(py, out, &most, fresh, &into)
        })
    }

    /// Checks a chunk as ``push`` would, without taking it: raises what ``push`` would raise.
    fn check(&self, py: Python<'_>, events: Events<'_>) -> PyResult<()> {
        with_view!(&events, |view| py.detach(|| lock(&self.live)?
            .stream
            .partitioner()
            .check(&view)
            .map_err(input_error)))
    }

    /// Appends a chunk a bounded batch at a time: an iterator of ``(t_end, frames)`` batches of
    /// at most ``max_bytes`` of frames each (and at least one frame), however many
    /// windows the chunk completes. The chunk is checked whole first; a refused chunk changes
    /// nothing. Another call on the stream (or another ``batches``) ends the iterator: its next
    /// step raises ``RuntimeError``.
    #[pyo3(signature = (events, max_bytes))]
    fn batches(slf: &Bound<'_, Self>, events: Events<'_>, max_bytes: &Bound<'_, PyAny>) -> PyResult<FrameBatches> {
        let py = slf.py();
        let budget = integer_as("max_bytes", max_bytes, "a whole number of bytes", "")?;
        let max_bytes = usize::try_from(budget).map_err(|_| {
            PyValueError::new_err(format!("max_bytes must be >= 0 (bytes of frames a batch), got {budget}"))
        })?;
        let this = slf.get();
        let (steps, generation) = with_view!(&events, |view| py.detach(|| {
            let mut live = lock(&this.live)?;
            live.generation += 1;
            live.stream
                .batches(&view, max_bytes, this.dtype)
                .map(|steps| (steps, live.generation))
                .map_err(frames_error)
        }))?;
        Ok(FrameBatches { stream: slf.clone().unbind(), events: events.hold(), steps: Mutex::new(steps), generation })
    }

    /// Declares that no event earlier than ``t`` will come; returns the frames that completes
    /// (into ``out`` if given).
    ///
    /// >>> t_end, x = astw.FrameStream(astw.Config(width=8, height=8), t0=0).advance(1_000)
    /// >>> t_end.tolist(), x.shape
    /// ([1000], (1, 2, 8, 8))
    #[pyo3(signature = (t, out=None))]
    fn advance<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<FramesOut<'py>> {
        let t = crate::errors::time("t", t)?;
        let most = move |stream: &astw_core::FrameStream| Ok(stream.most_frames_of_advance(t));
        let fresh = move |stream: &mut astw_core::FrameStream, dtype| with_cell!(dtype, C => stream.advance::<C>(t).map(C::frames));
        let into = move |stream: &mut astw_core::FrameStream, slots: &mut AnySlots<'_, '_>| on_slots!(slots, slots => stream.advance_into(t, slots));
        self.call(py, out, &most, fresh, &into)
    }

    /// Ends the stream and returns the remaining frames (into ``out`` if given).
    ///
    /// >>> stream = astw.FrameStream(astw.Config(width=8, height=8), "binary")
    /// >>> _ = stream.push((np.array([3]), np.array([4]), np.array([0]), np.array([1])))
    /// >>> t_end, x = stream.flush()
    /// >>> t_end.tolist(), x.shape, float(x[0, 0, 4, 3])
    /// ([1000], (1, 1, 8, 8), 1.0)
    #[pyo3(signature = (out=None))]
    fn flush<'py>(&self, py: Python<'py>, out: Option<&Bound<'py, PyAny>>) -> PyResult<FramesOut<'py>> {
        let most = |stream: &astw_core::FrameStream| Ok(stream.most_frames_of_flush());
        let fresh =
            |stream: &mut astw_core::FrameStream, dtype| with_cell!(dtype, C => stream.flush::<C>().map(C::frames));
        let into = |stream: &mut astw_core::FrameStream, slots: &mut AnySlots<'_, '_>| on_slots!(slots, slots => stream.flush_into(slots));
        self.call(py, out, &most, fresh, &into)
    }

    /// The most frames a ``push`` of ``events`` may complete: the first dimension an ``out=``
    /// for it needs (raises what ``push`` would raise for a refused chunk).
    fn most_frames(&self, py: Python<'_>, events: Events<'_>) -> PyResult<usize> {
        with_view!(&events, |view| py
            .detach(|| lock(&self.live)?.stream.most_frames_of_push(&view).map_err(frames_error)))
    }

    /// Lookback grids ``(k, gy, gx)`` of the frames the last call returned.
    #[getter]
    fn lookback<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<i64>>> {
        let lookback = lock(&self.live)?.lookback.clone();
        let shape = (lookback.len() / (self.grid.0 * self.grid.1), self.grid.0, self.grid.1);
        Ok(Array3::from_shape_vec(shape, lookback).expect("one grid per frame").into_pyarray(py))
    }

    /// The ``astw.Config`` this stream runs.
    #[getter]
    fn config(&self, py: Python<'_>) -> Py<Config> {
        self.config.clone_ref(py)
    }

    /// Where the clock started, if given.
    #[getter]
    fn t0(&self) -> Option<i64> {
        self.t0
    }

    /// The representation's name.
    #[getter]
    fn kind(&self) -> &'static str {
        self.representation.kind()
    }

    /// The NumPy dtype of its frames (``dtype=``).
    #[getter]
    fn dtype<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDescr> {
        match self.dtype {
            FrameDtype::Float32 => numpy::dtype::<f32>(py),
            FrameDtype::Int16 => numpy::dtype::<i16>(py),
            FrameDtype::Uint8 => numpy::dtype::<u8>(py),
        }
    }

    /// The threads its partitioner's buckets are worked on (``threads=``; None made it one
    /// per core). Frames render on the calling thread.
    #[getter]
    fn threads(&self, py: Python<'_>) -> PyResult<usize> {
        py.detach(|| Ok(lock(&self.live)?.stream.partitioner().threads()))
    }

    /// Events held in the buffer now.
    #[getter]
    fn buffered(&self, py: Python<'_>) -> PyResult<u64> {
        py.detach(|| Ok(lock(&self.live)?.stream.partitioner().buffered()))
    }

    /// Events accepted so far.
    #[getter]
    fn pushed(&self, py: Python<'_>) -> PyResult<u64> {
        py.detach(|| Ok(lock(&self.live)?.stream.partitioner().pushed()))
    }

    /// True after ``flush()``.
    #[getter]
    fn finished(&self, py: Python<'_>) -> PyResult<bool> {
        py.detach(|| Ok(lock(&self.live)?.stream.partitioner().is_finished()))
    }

    fn __reduce__(&self) -> PyResult<()> {
        Err(refuse_pickling("FrameStream"))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let config = self.config.bind(py).repr()?;
        let (pushed, buffered, finished, ring) = py.detach(|| {
            let live = lock(&self.live)?;
            let partitioner = live.stream.partitioner();
            let ring = live.ring.as_ref().map(|ring| ring.buffers.len());
            Ok::<_, PyErr>((partitioner.pushed(), partitioner.buffered(), partitioner.is_finished(), ring))
        })?;
        let mut arguments = format!("{config}, {:?}", self.representation.kind());
        match self.representation {
            Representation::Voxel { bins } => arguments += &format!(", bins={bins}"),
            Representation::StackedHistogram { bins, cutoff } => {
                arguments += &format!(", bins={bins}, cutoff={cutoff}")
            }
            Representation::ExpTimeSurface { tau } => arguments += &format!(", tau={tau}"),
            _ => {}
        }
        if let Some(t0) = self.t0 {
            arguments += &format!(", t0={t0}");
        }
        if self.dtype != FrameDtype::Float32 {
            arguments += &format!(", dtype={:?}", self.dtype.name());
        }
        if let Some(ring) = ring {
            arguments += &format!(", ring={ring}");
        }
        let finished = if finished { "True" } else { "False" };
        Ok(format!("FrameStream({arguments}, pushed={pushed}, buffered={buffered}, finished={finished})"))
    }
}

/// The batches of one chunk pushed into a ``FrameStream`` (see ``FrameStream.batches``).
#[pyclass(module = "astw._astw", frozen, name = "FrameBatches")]
pub(crate) struct FrameBatches {
    stream: Py<FrameStream>,
    events: crate::events::HeldEvents,
    steps: Mutex<astw_core::Steps>,
    generation: u64,
}

#[pymethods]
impl FrameBatches {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<Option<FramesOut<'py>>> {
        let stream = self.stream.bind(py).get();
        let events = self.events.borrow(py)?;
        let batch = with_view!(&events, |view| detach(py, || {
            let mut live = lock(&stream.live)?;
            if live.generation != self.generation {
                return Err(PyRuntimeError::new_err(
                    "the stream was pushed, advanced or flushed (or batched again) while these batches were taken; \
                     take a chunk's batches to the end before the next call",
                ));
            }
            let mut steps = lock(&self.steps)?;
            let stream_live = &mut live.stream;
            let batch = match stream.dtype {
                FrameDtype::Float32 => stream_live.next_batch(&mut steps, &view).map(|b| b.map(f32::frames)),
                FrameDtype::Int16 => stream_live.next_batch(&mut steps, &view).map(|b| b.map(i16::frames)),
                FrameDtype::Uint8 => stream_live.next_batch(&mut steps, &view).map(|b| b.map(u8::frames)),
            };
            // The chunk all in (None), or a step refused (Err): nothing to hand on.
            let Some(mut frames) = batch.map_err(frames_error)? else { return Ok(None) };
            live.lookback = frames.take_lookback();
            Ok(Some(frames))
        }))?;
        batch.map(|frames| frames.arrays(py, stream.shape)).transpose()
    }
}

/// RVT's stacked histogram of a chunk of events (see ``astw.rvt_stacked_histogram``):
/// uint8 ``(2 * bins, height, width)``.
#[pyfunction]
#[pyo3(signature = (events, height, width, *, bins, cutoff))]
pub(crate) fn rvt_stacked_histogram<'py>(
    py: Python<'py>,
    events: Events<'py>,
    height: &Bound<'py, PyAny>,
    width: &Bound<'py, PyAny>,
    bins: &Bound<'py, PyAny>,
    cutoff: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let (height, width) = (integer("height", height)?, integer("width", width)?);
    let (bins, cutoff) = (integer("bins", bins)?, integer("cutoff", cutoff)?);
    let histogram = with_view!(&events, |view| {
        detach(py, || astw_core::rvt_histogram(&view, bins, cutoff, height, width).map_err(histogram_error))
    })?;
    // Checked by the engine: each within 1..=65535 or 1..=1024.
    let shape = (2 * bins as usize, height as usize, width as usize);
    Ok(Array3::from_shape_vec(shape, histogram).expect("(2 * bins, H, W)").into_pyarray(py))
}
