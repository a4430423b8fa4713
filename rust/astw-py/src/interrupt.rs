//! Ctrl-C during a long engine call. The engine works with the GIL released, where Python's
//! signal handlers cannot run; it asks between steps of work ([`astw_core::interrupt`]), and
//! on the main thread (the only one Python runs them on) this answers by running them: the
//! exception one raises (Ctrl-C's `KeyboardInterrupt`) stops the call and becomes its result.

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use std::cell::{Cell, RefCell};

thread_local! {
    /// What a signal handler raised during this thread's call.
    static RAISED: RefCell<Option<PyErr>> = const { RefCell::new(None) };
    static ON_MAIN: Cell<Option<bool>> = const { Cell::new(None) };
}

/// Python's main thread, and `_thread.get_ident`, a builtin: calling it runs no bytecode, so
/// no signal handler can run (and be lost) inside it.
static MAIN_THREAD: PyOnceLock<(u64, Py<PyAny>)> = PyOnceLock::new();

/// Learns which thread is Python's main one (at import).
pub(crate) fn remember_main_thread(py: Python<'_>) -> PyResult<()> {
    MAIN_THREAD.get_or_try_init(py, || {
        let main = py.import("threading")?.call_method0("main_thread")?.getattr("ident")?.extract()?;
        Ok::<_, PyErr>((main, py.import("_thread")?.getattr("get_ident")?.unbind()))
    })?;
    Ok(())
}

/// Whether this is Python's main thread, learnt once per thread.
fn on_main_thread(py: Python<'_>) -> bool {
    ON_MAIN.get().unwrap_or_else(|| {
        let main = MAIN_THREAD.get(py).is_some_and(|(main, get_ident)| {
            get_ident.call0(py).and_then(|ident| ident.extract::<u64>(py)).is_ok_and(|ident| ident == *main)
        });
        ON_MAIN.set(Some(main));
        main
    })
}

/// `py.detach(work)`, stoppable by a signal on the main thread: an exception its handler
/// raises is returned in place of whatever the stopped call returned.
pub(crate) fn detach<T: Send>(py: Python<'_>, work: impl Send + FnOnce() -> PyResult<T>) -> PyResult<T> {
    if !on_main_thread(py) {
        return py.detach(work);
    }
    let result = py.detach(|| astw_core::interrupt::asking(run_signal_handlers, work));
    match RAISED.take() {
        Some(raised) => Err(raised),
        None => result,
    }
}

/// Runs Python's pending signal handlers; true if one raised.
fn run_signal_handlers() -> bool {
    Python::attach(|py| match py.check_signals() {
        Ok(()) => false,
        Err(raised) => {
            RAISED.set(Some(raised));
            true
        }
    })
}
