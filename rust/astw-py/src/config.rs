//! `astw.Config`: the ASTW parameters, one frozen object validated once, by the core's rules.

use astw_core::{Controller, Parameters};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat, PyTuple, PyType};

use crate::errors::{config_error, integer, integer_as, real};

/// ASTW parameters (SPEC.md section 2). Immutable, compared and hashed by value, pickled as
/// its parameters (and checked again when unpickled); invalid values raise ``ValueError``
/// naming the parameter, values of the wrong type ``TypeError``.
///
/// Times (``t_ref``, ``dt_min``, ``dt_max``) are in the stream's time unit, microseconds by
/// convention. ``gamma`` is the target number of events per pixel inside a window.
///
/// >>> cfg = Config(width=640, height=480)
/// >>> cfg.grid
/// (120, 160)
/// >>> Config(width=640, height=480, kernel=2)
/// Traceback (most recent call last):
/// ValueError: kernel must be odd and >= 1 (1 = no spatial smoothing), got 2
#[pyclass(module = "astw", frozen, name = "Config")]
#[derive(Clone)]
pub(crate) struct Config {
    pub(crate) inner: astw_core::Config,
}

const FIELDS: [&str; 11] =
    ["width", "height", "patch_size", "gamma", "t_ref", "dt_min", "dt_max", "alpha", "kernel", "controller", "events"];

/// Sets one parameter by name from a Python value.
fn set(parameters: &mut Parameters, name: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
    match name {
        "width" => parameters.width = integer(name, value)?,
        "height" => parameters.height = integer(name, value)?,
        "patch_size" => parameters.patch_size = integer(name, value)?,
        "gamma" => parameters.gamma = real(name, value)?,
        "t_ref" => parameters.t_ref = integer(name, value)?,
        "dt_min" => parameters.dt_min = integer(name, value)?,
        "dt_max" => parameters.dt_max = integer(name, value)?,
        "alpha" => parameters.alpha = real(name, value)?,
        "kernel" => parameters.kernel = integer(name, value)?,
        "controller" => {
            let name = value.extract::<String>().map_err(|_| {
                PyTypeError::new_err("controller must be a string: \"paper\", \"occupancy\" or \"events\"")
            })?;
            parameters.controller = Controller::parse(&name).map_err(config_error)?;
        }
        "events" => parameters.events = if value.is_none() { None } else { Some(integer(name, value)?) },
        other => {
            return Err(PyTypeError::new_err(format!(
                "Config has no parameter {other:?}; the parameters are {}",
                FIELDS.join(", ")
            )))
        }
    }
    Ok(())
}

fn with_changes(mut parameters: Parameters, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Config> {
    for (name, value) in changes.into_iter().flatten() {
        set(&mut parameters, &name.extract::<String>()?, &value)?;
    }
    let inner = astw_core::Config::from_parameters(parameters).map_err(config_error)?;
    Ok(Config { inner })
}

/// [`with_changes`] for a preset (`Config.fixed`, ...) that sets `set`: changing one of them
/// would make another config under the preset's name, so it is refused with where to go.
fn preset(name: &str, parameters: Parameters, set: &[&str], changes: Option<&Bound<'_, PyDict>>) -> PyResult<Config> {
    for (key, _) in changes.into_iter().flatten() {
        let key = key.extract::<String>()?;
        if set.contains(&key.as_str()) {
            return Err(PyTypeError::new_err(format!(
                "Config.{name}() sets {}; {key}= would change what it is: give the parameters to Config(...) \
                 instead",
                set.join(", ")
            )));
        }
    }
    with_changes(parameters, changes)
}

/// A `window=` argument: an integer length of time, at least 1.
fn window_length(window: &Bound<'_, PyAny>) -> PyResult<i64> {
    let window = integer_as("window", window, "an integer length of time (µs by convention)", "")?;
    if window < 1 {
        return Err(PyValueError::new_err(format!("window must be >= 1 (time units), got {window}")));
    }
    Ok(window)
}

impl Config {
    /// The config behind a Python argument, refused with advice unless it is an `astw.Config`.
    pub(crate) fn of(value: &Bound<'_, PyAny>) -> PyResult<astw_core::Config> {
        match value.cast::<Config>() {
            Ok(config) => Ok(config.get().inner.clone()),
            Err(_) => Err(PyTypeError::new_err(format!(
                "config must be an astw.Config, got {}",
                value.get_type().name().map_or_else(|_| "?".to_string(), |name| name.to_string())
            ))),
        }
    }

    fn values<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let c = &self.inner;
        let events = match c.controller {
            Controller::Events(events) => Some(events),
            _ => None,
        };
        (
            c.width,
            c.height,
            c.patch_size,
            c.gamma,
            c.t_ref,
            c.dt_min,
            c.dt_max,
            c.alpha,
            c.kernel,
            c.controller.name(),
            events,
        )
            .into_pyobject(py)
    }
}

#[pymethods]
impl Config {
    #[new]
    #[pyo3(signature = (width, height, patch_size=None, gamma=None, t_ref=None, dt_min=None, dt_max=None, alpha=None, kernel=None, controller=None, events=None))]
    #[allow(clippy::too_many_arguments)] // the Python constructor's keywords, one per parameter
    fn new(
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        patch_size: Option<&Bound<'_, PyAny>>,
        gamma: Option<&Bound<'_, PyAny>>,
        t_ref: Option<&Bound<'_, PyAny>>,
        dt_min: Option<&Bound<'_, PyAny>>,
        dt_max: Option<&Bound<'_, PyAny>>,
        alpha: Option<&Bound<'_, PyAny>>,
        kernel: Option<&Bound<'_, PyAny>>,
        controller: Option<&Bound<'_, PyAny>>,
        events: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let mut parameters = Parameters::new(integer("width", width)?, integer("height", height)?);
        let given = [patch_size, gamma, t_ref, dt_min, dt_max, alpha, kernel, controller, events];
        for (name, value) in FIELDS[2..].iter().zip(given) {
            if let Some(value) = value {
                set(&mut parameters, name, value)?;
            }
        }
        let inner = astw_core::Config::from_parameters(parameters).map_err(config_error)?;
        Ok(Config { inner })
    }

    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }
    #[getter]
    fn patch_size(&self) -> u32 {
        self.inner.patch_size
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.inner.gamma
    }
    #[getter]
    fn t_ref(&self) -> i64 {
        self.inner.t_ref
    }
    #[getter]
    fn dt_min(&self) -> i64 {
        self.inner.dt_min
    }
    #[getter]
    fn dt_max(&self) -> i64 {
        self.inner.dt_max
    }
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.alpha
    }
    #[getter]
    fn kernel(&self) -> u32 {
        self.inner.kernel
    }
    #[getter]
    fn controller(&self) -> &'static str {
        self.inner.controller.name()
    }
    /// The events a window closes after with ``controller="events"``, else None.
    #[getter]
    fn events(&self) -> Option<u64> {
        match self.inner.controller {
            Controller::Events(events) => Some(events),
            _ => None,
        }
    }

    /// ``(gy, gx)``: patch rows ``ceil(height / patch_size)`` and columns
    /// ``ceil(width / patch_size)``.
    ///
    /// >>> Config(width=30, height=22).grid
    /// (6, 8)
    #[getter]
    fn grid(&self) -> (usize, usize) {
        self.inner.grid_shape()
    }

    /// A copy with some parameters changed (and checked again).
    ///
    /// >>> Config(width=640, height=480).replace(kernel=1).kernel
    /// 1
    #[pyo3(signature = (**changes))]
    fn replace(&self, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut parameters = self.inner.parameters();
        // A new controller does not inherit the old one's event count.
        if let Some(changes) = changes {
            if changes.contains("controller")? && !changes.contains("events")? {
                parameters.events = None;
            }
        }
        with_changes(parameters, changes)
    }

    /// The fixed-window baseline (the paper's comparison): ``dt_min = dt_max = window``, so
    /// every window is ``[t_start + k * window, t_start + (k + 1) * window)``, as Tonic's
    /// ``SliceByTime(time_window=window, include_incomplete=True)`` (which, unlike this, drops
    /// an event lying exactly on the last boundary).
    ///
    /// >>> Config.fixed(640, 480, 10_000).dt_max
    /// 10000
    #[classmethod]
    #[pyo3(signature = (width, height, window, **changes))]
    fn fixed(
        _class: &Bound<'_, PyType>,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        window: &Bound<'_, PyAny>,
        changes: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let window = window_length(window)?;
        let parameters = Parameters {
            dt_min: window,
            dt_max: window,
            ..Parameters::new(integer("width", width)?, integer("height", height)?)
        };
        preset("fixed", parameters, &["dt_min", "dt_max"], changes)
    }

    /// The global adaptive window (the paper's "w/o patching" ablation): one patch covers the
    /// whole sensor, so all pixels share one window ``γ / D`` of the mean density.
    ///
    /// The other ablations are plain parameters: ``kernel=1`` (no spatial smoothing) and
    /// ``alpha=1.0`` (no temporal smoothing).
    ///
    /// >>> Config.global_adaptive(640, 480).grid
    /// (1, 1)
    #[classmethod]
    #[pyo3(signature = (width, height, **changes))]
    fn global_adaptive(
        _class: &Bound<'_, PyType>,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        changes: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let (width, height) = (integer("width", width)?, integer("height", height)?);
        let parameters = Parameters { patch_size: width.max(height), kernel: 1, ..Parameters::new(width, height) };
        preset("global_adaptive", parameters, &["patch_size", "kernel"], changes)
    }

    /// Metavision's mixed slicing: one window for the whole sensor that closes just after its
    /// ``events``-th event or ``window`` after it opened, whichever comes first
    /// (``controller="events"``, ``dt_min=1``, ``dt_max=window``). Events sharing the
    /// closing event's timestamp fall in the same window.
    ///
    /// >>> Config.mixed(640, 480, events=20_000, window=10_000).events
    /// 20000
    #[classmethod]
    #[pyo3(signature = (width, height, events, window, **changes))]
    fn mixed(
        _class: &Bound<'_, PyType>,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        events: &Bound<'_, PyAny>,
        window: &Bound<'_, PyAny>,
        changes: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let parameters = Parameters {
            controller: Controller::Events(0),
            events: Some(integer("events", events)?),
            dt_min: 1,
            dt_max: window_length(window)?,
            ..Parameters::new(integer("width", width)?, integer("height", height)?)
        };
        preset("mixed", parameters, &["controller", "events", "dt_min", "dt_max"], changes)
    }

    /// The parameters by name, as the constructor takes them (``events`` only with
    /// ``controller="events"``).
    ///
    /// >>> Config(width=64, height=48).to_dict()["patch_size"]
    /// 4
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        for (name, value) in FIELDS.iter().zip(self.values(py)?.iter()) {
            // `events` belongs to controller="events" only.
            if !value.is_none() {
                dict.set_item(name, value)?;
            }
        }
        Ok(dict)
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<Config>().is_ok_and(|other| other.get().inner == self.inner)
    }

    fn __hash__(&self, py: Python<'_>) -> PyResult<isize> {
        self.values(py)?.hash()
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyType>, Bound<'py, PyTuple>)> {
        Ok((py.get_type::<Config>(), self.values(py)?))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let c = &self.inner;
        let float = |value: f64| PyFloat::new(py, value).repr().map(|repr| repr.to_string());
        let controller = match c.controller {
            Controller::Paper => String::new(),
            Controller::Events(events) => format!(", controller='events', events={events}"),
            other => format!(", controller='{}'", other.name()),
        };
        Ok(format!(
            "Config(width={}, height={}, patch_size={}, gamma={}, t_ref={}, dt_min={}, dt_max={}, alpha={}, kernel={}{})",
            c.width,
            c.height,
            c.patch_size,
            float(c.gamma)?,
            c.t_ref,
            c.dt_min,
            c.dt_max,
            float(c.alpha)?,
            c.kernel,
            controller
        ))
    }
}
