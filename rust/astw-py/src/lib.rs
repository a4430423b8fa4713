//! PyO3 layer of astw, one module per Python module: arrays in, an `astw-core` call with the
//! GIL released, arrays out, core errors mapped to the Python exceptions SPEC.md names. No
//! algorithm and no rule lives here.

mod config;
mod errors;
mod events;
mod filters;
mod frames;
mod interrupt;
mod io;
mod out;
mod partition;
mod shared;
mod window;

use pyo3::prelude::*;
use pyo3::types::IntoPyDict;

/// Frees the buffers astw keeps for reuse (of dropped windows, partitioners and frame
/// plans) and returns how many bytes that gave back; what they may hold is bounded (see
/// ``astw_core::memory``), and they refill as streams run again.
///
/// >>> astw.release_memory() >= 0
/// True
#[pyfunction]
fn release_memory(py: Python<'_>) -> usize {
    py.detach(astw_core::release_memory)
}

/// Bytes astw keeps for reuse now (see ``release_memory``).
///
/// >>> astw.pooled_bytes() >= 0
/// True
#[pyfunction]
fn pooled_bytes(py: Python<'_>) -> usize {
    py.detach(astw_core::pooled_bytes)
}

/// Run by Python in every forked child (``os.register_at_fork``): the child has none of its
/// parent's threads, so the engine's pools start anew there (``astw_core::after_fork``).
#[pyfunction]
#[pyo3(name = "_after_fork")]
fn after_fork() {
    astw_core::after_fork();
}

#[pymodule]
fn _astw(module: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = module.py();
    interrupt::remember_main_thread(py)?;
    module.add_class::<config::Config>()?;
    module.add_class::<partition::Partitioner>()?;
    module.add_class::<partition::Partition>()?;
    module.add_class::<frames::FrameStream>()?;
    module.add_class::<frames::FrameBatches>()?;
    module.add_class::<window::Window>()?;
    module.add_class::<filters::EventFilter>()?;
    module.add_class::<io::Reader>()?;
    module.add_class::<io::ColumnPolicy>()?;
    module.add_function(wrap_pyfunction!(io::check_options, module)?)?;
    module.add_function(wrap_pyfunction!(io::detect_format, module)?)?;
    module.add("FORMATS", astw_core::io::FORMATS.to_vec())?;
    module.add("_SEEK_MARGIN", astw_core::io::SEEK_MARGIN)?;
    module.add_function(wrap_pyfunction!(frames::frames, module)?)?;
    module.add_function(wrap_pyfunction!(frames::channels, module)?)?;
    module.add_function(wrap_pyfunction!(frames::rvt_stacked_histogram, module)?)?;
    module.add_function(wrap_pyfunction!(window::_restore_window, module)?)?;
    module.add_function(wrap_pyfunction!(errors::integer_argument, module)?)?;
    module.add_function(wrap_pyfunction!(errors::pixels_argument, module)?)?;
    module.add_function(wrap_pyfunction!(errors::real_argument, module)?)?;
    module.add_function(wrap_pyfunction!(errors::time_argument, module)?)?;
    module.add_function(wrap_pyfunction!(errors::threads_argument, module)?)?;
    module.add_function(wrap_pyfunction!(errors::count_argument, module)?)?;
    module.add_function(wrap_pyfunction!(errors::workers_argument, module)?)?;
    module.add_function(wrap_pyfunction!(release_memory, module)?)?;
    module.add_function(wrap_pyfunction!(pooled_bytes, module)?)?;
    let after_fork = wrap_pyfunction!(after_fork, module)?;
    module.add_function(after_fork.clone())?;
    // A DataLoader's workers (fork, by default on Linux) must not wait on threads they lack.
    if let Ok(register) = py.import("os")?.getattr("register_at_fork") {
        register.call((), Some(&[("after_in_child", after_fork)].into_py_dict(py)?))?;
    }
    module.add("EVENT_DTYPE", events::event_dtype(py)?)?;
    module.add("EVENT_RECORD_SIZE", astw_core::EVENT_RECORD_SIZE)?;
    module.add("STEP_EVENTS", astw_core::STEP_EVENTS)?;
    module.add("STEP_WINDOWS", astw_core::STEP_WINDOWS)?;
    module.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
