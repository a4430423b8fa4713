//! `astw.Partitioner` (a live stream) and `astw.partition` (a whole recording, as an
//! iterator): the core's partitioner behind a mutex, so any thread may call either.

use std::collections::VecDeque;
use std::sync::Mutex;

use astw_core::Steps;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

use crate::config::Config;
use crate::errors::{config_error, input_error, optional_time, threads, time};
use crate::events::{with_view, Events, HeldEvents};
use crate::interrupt::detach;
use crate::shared::lock;
use crate::window::Window;

/// A live stream's state (its buffer, clock and windows' leases) stays in its process; what
/// can travel is its config, and windows, which pickle.
pub(crate) fn refuse_pickling(name: &str) -> PyErr {
    PyTypeError::new_err(format!(
        "a {name} holds a live stream's state and cannot be pickled; pickle its config and build a new {name} \
         where it is needed"
    ))
}

fn windows(windows: Vec<astw_core::Window>) -> Vec<Window> {
    windows.into_iter().map(Window::from).collect()
}

/// ASTW over a live stream: push chunks of any size, get each window as soon as every event
/// before its tick is known. The windows are the same however the stream is split, and equal
/// to ``astw.partition`` of the whole. See ``astw.Partitioner``.
#[pyclass(module = "astw._astw", frozen, subclass, name = "Partitioner")]
pub(crate) struct Partitioner {
    inner: Mutex<astw_core::Partitioner>,
    config: Py<Config>,
    t0: Option<i64>,
}

#[pymethods]
impl Partitioner {
    #[new]
    #[pyo3(signature = (config, t0=None, *, threads=None))]
    fn new(
        config: &Bound<'_, PyAny>,
        t0: Option<&Bound<'_, PyAny>>,
        threads: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let core = Config::of(config)?;
        let t0 = optional_time("t0", t0)?;
        let inner =
            astw_core::Partitioner::with_threads(core.clone(), t0, self::threads(threads)?).map_err(config_error)?;
        Ok(Partitioner { inner: Mutex::new(inner), config: Py::new(config.py(), Config { inner: core })?, t0 })
    }

    /// Appends a chunk (as ``astw._events.prepare`` lays it out) and returns the windows it
    /// completes. A refused chunk changes nothing.
    fn push(&self, py: Python<'_>, events: Events<'_>) -> PyResult<Vec<Window>> {
        let completed = with_view!(&events, |view| detach(py, || lock(&self.inner)?.push(&view).map_err(input_error)));
        Ok(windows(completed?))
    }

    /// Checks a chunk as ``push`` would, without taking it: raises what ``push`` would raise.
    fn check(&self, py: Python<'_>, events: Events<'_>) -> PyResult<()> {
        with_view!(&events, |view| py.detach(|| lock(&self.inner)?.check(&view).map_err(input_error)))
    }

    /// Declares that no event earlier than ``t`` will come (a watermark, for live cameras in
    /// quiet scenes) and returns the windows that completes. Later chunks must not go below
    /// ``t``.
    ///
    /// >>> p = astw.Partitioner(astw.Config(width=8, height=8), t0=0)
    /// >>> [w.t_end for w in p.advance(1000)]
    /// [1000]
    fn advance(&self, py: Python<'_>, t: &Bound<'_, PyAny>) -> PyResult<Vec<Window>> {
        let t = time("t", t)?;
        Ok(windows(detach(py, || lock(&self.inner)?.advance(t).map_err(input_error))?))
    }

    /// Ends the stream: returns the remaining windows, up to and including the first tick
    /// past the last event. The partitioner is finished afterwards (push raises RuntimeError).
    ///
    /// >>> p = astw.Partitioner(astw.Config(width=8, height=8))
    /// >>> [w.t_end for w in p.push((np.array([1, 2]), np.array([1, 1]), np.array([0, 1_500]), np.array([1, 0])))]
    /// [1000]
    /// >>> [(w.t_end, len(w)) for w in p.flush()]
    /// [(109800, 2)]
    fn flush(&self, py: Python<'_>) -> PyResult<Vec<Window>> {
        Ok(windows(detach(py, || lock(&self.inner)?.flush().map_err(input_error))?))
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

    /// Events held in the buffer now: what the clock may still need (the last
    /// ``max(t_ref, dt_max)`` plus one step, and events pushed ahead of it) and what windows
    /// still alive read (at most ``dt_max`` or 65,536 events more), at most twice over.
    #[getter]
    fn buffered(&self, py: Python<'_>) -> PyResult<u64> {
        py.detach(|| Ok(lock(&self.inner)?.buffered()))
    }

    /// Events accepted so far; the next event's stream index.
    #[getter]
    fn pushed(&self, py: Python<'_>) -> PyResult<u64> {
        py.detach(|| Ok(lock(&self.inner)?.pushed()))
    }

    /// True after ``flush()``.
    #[getter]
    fn finished(&self, py: Python<'_>) -> PyResult<bool> {
        py.detach(|| Ok(lock(&self.inner)?.is_finished()))
    }

    /// The threads its buckets are worked on (``threads=``; None made it one per core).
    #[getter]
    fn threads(&self, py: Python<'_>) -> PyResult<usize> {
        py.detach(|| Ok(lock(&self.inner)?.threads()))
    }

    /// ``T_k`` of the next window to come, once the clock has started (else None).
    #[getter]
    fn next_tick(&self, py: Python<'_>) -> PyResult<Option<i64>> {
        py.detach(|| Ok(lock(&self.inner)?.next_tick()))
    }

    fn __reduce__(&self) -> PyResult<()> {
        Err(refuse_pickling("Partitioner"))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let config = self.config.bind(py).repr()?;
        let t0 = self.t0.map_or("None".to_string(), |t0| t0.to_string());
        let (pushed, next_tick, finished) = py.detach(|| {
            let inner = lock(&self.inner)?;
            Ok::<_, PyErr>((inner.pushed(), inner.next_tick(), inner.is_finished()))
        })?;
        let next_tick = next_tick.map_or("None".to_string(), |tick| tick.to_string());
        let finished = if finished { "True" } else { "False" };
        Ok(format!("Partitioner({config}, t0={t0}, pushed={pushed}, next_tick={next_tick}, finished={finished})"))
    }
}

struct Progress {
    partitioner: astw_core::Partitioner,
    steps: Steps,
    pending: VecDeque<astw_core::Window>,
}

/// The windows of a whole recording, as ``astw.partition`` returns them: an iterator that
/// pushes the recording a bounded piece at a time (``astw_core::Steps``), with the GIL
/// released. The recording was checked whole when the iterator was made.
#[pyclass(module = "astw._astw", frozen, name = "Partition")]
pub(crate) struct Partition {
    events: HeldEvents,
    progress: Mutex<Progress>,
}

#[pymethods]
impl Partition {
    #[new]
    #[pyo3(signature = (events, config, t0, chunk_events, threads))]
    fn new(
        py: Python<'_>,
        events: Events<'_>,
        config: &Bound<'_, PyAny>,
        t0: Option<&Bound<'_, PyAny>>,
        chunk_events: &Bound<'_, PyAny>,
        threads: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (config, t0, threads) = (Config::of(config)?, optional_time("t0", t0)?, self::threads(threads)?);
        let chunk_events = crate::errors::count("chunk_events", chunk_events)?;
        let partitioner = astw_core::Partitioner::with_threads(config, t0, threads).map_err(config_error)?;
        let steps = with_view!(&events, |view| py.detach(|| Steps::new(&partitioner, &view, chunk_events)))
            .map_err(input_error)?;
        let progress = Progress { partitioner, steps, pending: VecDeque::new() };
        Ok(Partition { events: events.hold(), progress: Mutex::new(progress) })
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<Window>> {
        let events = self.events.borrow(py)?;
        let next = with_view!(&events, |view| detach(py, || {
            let mut progress = lock(&self.progress)?;
            let Progress { partitioner, steps, pending } = &mut *progress;
            while pending.is_empty()
                && steps.step(partitioner, &view, |tick| pending.push_back(tick.to_window())).map_err(input_error)?
            {
            }
            Ok(pending.pop_front())
        }));
        Ok(next?.map(Window::from))
    }

    /// Windows completed by the last step and not yet returned (at most
    /// ``2 * STEP_WINDOWS + 1``).
    #[getter]
    fn pending(&self, py: Python<'_>) -> PyResult<usize> {
        py.detach(|| Ok(lock(&self.progress)?.pending.len()))
    }

    fn __reduce__(&self) -> PyResult<()> {
        Err(refuse_pickling("partition iterator"))
    }
}
