//! The partitioner's parameters (SPEC.md section 2) and their validation.

use thiserror::Error;

/// The most patches a grid may have: 2^24 (patch_size 1 on a 4096 x 4096 sensor; 4K UHD
/// sensors at patch_size 1 have 8.3 M). Beyond it every window's grids alone take over 256 MB,
/// and the grid state several GB.
pub const MAX_PATCHES: usize = 1 << 24;

/// A parameter that breaks its rule; the message names the parameter and the rule.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{name} {rule}, got {value}")]
pub struct ConfigError {
    /// The parameter's name as the Python API spells it.
    pub name: &'static str,
    /// What the value must be, phrased to complete "NAME must ...".
    pub rule: String,
    /// The offending value, formatted.
    pub value: String,
}

fn invalid(name: &'static str, rule: impl Into<String>, value: impl ToString) -> ConfigError {
    ConfigError { name, rule: rule.into(), value: value.to_string() }
}

/// How each patch's window is chosen at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Controller {
    /// The paper's open-loop rule `G = floor(clamp(gamma / Db))` (SPEC.md section 3).
    #[default]
    Paper,
    /// Closed loop: the shortest window lighting half of the patch's pixels, measured from
    /// its events, and a first tick once the patches so filled hold half of the events
    /// (docs/algorithm.md).
    Occupancy,
    /// One window for the whole sensor that closes after this many events or `dt_max`,
    /// whichever comes first (Metavision's mixed slicing; docs/algorithm.md).
    Events(u64),
}

impl Controller {
    /// The name the Python API uses.
    pub fn name(self) -> &'static str {
        match self {
            Controller::Paper => "paper",
            Controller::Occupancy => "occupancy",
            Controller::Events(_) => "events",
        }
    }

    /// The controller of a name, as the Python API spells it (`"events"` with a count of 0,
    /// set by [`Parameters::events`]).
    pub fn parse(name: &str) -> Result<Self, ConfigError> {
        match name {
            "paper" => Ok(Controller::Paper),
            "occupancy" => Ok(Controller::Occupancy),
            "events" => Ok(Controller::Events(0)),
            other => Err(invalid("controller", "must be \"paper\", \"occupancy\" or \"events\"", format!("{other:?}"))),
        }
    }
}

/// ASTW parameters. Build with [`Config::new`] so that every rule is checked.
///
/// ```
/// let cfg = astw_core::Config::new(640, 480).unwrap();
/// assert_eq!(cfg.grid_shape(), (120, 160));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub width: u32,
    pub height: u32,
    pub patch_size: u32,
    pub gamma: f64,
    pub t_ref: i64,
    pub dt_min: i64,
    pub dt_max: i64,
    pub alpha: f64,
    pub kernel: u32,
    pub controller: Controller,
}

/// The parameters of a [`Config`] before they are checked, in types wide enough for any
/// value a caller may give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parameters {
    pub width: i64,
    pub height: i64,
    pub patch_size: i64,
    pub gamma: f64,
    pub t_ref: i64,
    pub dt_min: i64,
    pub dt_max: i64,
    pub alpha: f64,
    pub kernel: i64,
    pub controller: Controller,
    /// The window's event count with `controller = "events"`.
    pub events: Option<i64>,
}

impl Parameters {
    /// The defaults of SPEC.md section 2 for a `width` x `height` sensor.
    pub fn new(width: i64, height: i64) -> Self {
        Parameters {
            width,
            height,
            patch_size: 4,
            gamma: 1.7,
            t_ref: 250_000,
            dt_min: 1_000,
            dt_max: 250_000,
            alpha: 0.5,
            kernel: 3,
            controller: Controller::Paper,
            events: None,
        }
    }
}

/// The longest `t_ref`, `dt_min` and `dt_max`: with timestamps within ±2^62 (`TIME_LIMIT`),
/// every sum of a time and a window the engine forms stays inside an i64.
pub const MAX_SPAN: i64 = 1 << 61;

/// The most threads one partitioner or rendering call runs on. The work's serial share bounds
/// the speed-up well below this (docs/design.md), and starting a pool takes time growing with
/// the square of its threads: 256 start in tens of milliseconds, 40,000 would take hours.
pub const MOST_THREADS: usize = 256;

/// The threads a `threads` argument runs on: 0 is one per core (at most [`MOST_THREADS`]),
/// any other count up to [`MOST_THREADS`] is itself.
///
/// ```
/// use astw_core::{threads_for, MOST_THREADS};
/// assert_eq!(threads_for(3), Ok(3));
/// assert!((1..=MOST_THREADS).contains(&threads_for(0).unwrap()));
/// assert!(threads_for(MOST_THREADS + 1).is_err());
/// ```
pub fn threads_for(threads: usize) -> Result<usize, ConfigError> {
    match threads {
        0 => Ok(std::thread::available_parallelism().map_or(1, usize::from).min(MOST_THREADS)),
        1..=MOST_THREADS => Ok(threads),
        _ => Err(invalid("threads", format!("must be at most {MOST_THREADS} (0 for one per core)"), threads)),
    }
}

/// The rule of a sensor's width and height, in the words of every error that refuses one.
pub const SENSOR_SIDE: &str = "must be between 1 and 65535 pixels";

/// `value` as a sensor's width or height, if it keeps [`SENSOR_SIDE`] (pixel coordinates are
/// 16-bit).
///
/// ```
/// assert_eq!((astw_core::sensor_side(640), astw_core::sensor_side(0)), (Some(640), None));
/// ```
pub fn sensor_side(value: i64) -> Option<u32> {
    u32::try_from(value).ok().filter(|side| (1..=65535).contains(side))
}

/// `t_ref * (kernel * patch_size)^2` must stay below this so that `R * A` is an exact double.
const EXACT_PRODUCT_LIMIT: u128 = 1 << 53;

impl Config {
    /// The defaults of SPEC.md section 2 for a `width` x `height` sensor.
    pub fn new(width: u32, height: u32) -> Result<Self, ConfigError> {
        Self::from_parameters(Parameters::new(i64::from(width), i64::from(height)))
    }

    /// A config from unchecked values (as a binding receives them): each rule of SPEC.md
    /// section 2 is checked before any value is narrowed.
    ///
    /// ```
    /// use astw_core::{Config, Parameters};
    /// let err = Config::from_parameters(Parameters { width: -5, ..Parameters::new(640, 480) });
    /// assert_eq!(err.unwrap_err().to_string(), "width must be between 1 and 65535 pixels, got -5");
    /// ```
    pub fn from_parameters(raw: Parameters) -> Result<Self, ConfigError> {
        let side = |name, value| sensor_side(value).ok_or_else(|| invalid(name, SENSOR_SIDE, value));
        let (width, height) = (side("width", raw.width)?, side("height", raw.height)?);
        let narrow = |name: &'static str, value: i64, rule: &str| {
            u32::try_from(value).ok().filter(|&v| v >= 1).ok_or_else(|| invalid(name, rule, value))
        };
        let config = Config {
            width,
            height,
            patch_size: narrow("patch_size", raw.patch_size, "must be >= 1 (and below 2^32)")?,
            gamma: raw.gamma,
            t_ref: raw.t_ref,
            dt_min: raw.dt_min,
            dt_max: raw.dt_max,
            alpha: raw.alpha,
            kernel: narrow("kernel", raw.kernel, "must be odd and >= 1 (1 = no spatial smoothing)")?,
            controller: match (raw.controller, raw.events) {
                (Controller::Events(_), Some(events)) if events >= 1 => Controller::Events(events as u64),
                (Controller::Events(_), events) => {
                    return Err(invalid(
                        "events",
                        "must be given, >= 1, with controller=\"events\" (the events a window closes after)",
                        events.map_or("None".to_string(), |events| events.to_string()),
                    ))
                }
                (other, None) => other,
                (_, Some(events)) => {
                    return Err(invalid("events", "is only for controller=\"events\"; leave it out", events))
                }
            },
        };
        config.validate()?;
        Ok(config)
    }

    /// The parameters as given, for [`Config::from_parameters`] after a change.
    pub fn parameters(&self) -> Parameters {
        Parameters {
            width: i64::from(self.width),
            height: i64::from(self.height),
            patch_size: i64::from(self.patch_size),
            gamma: self.gamma,
            t_ref: self.t_ref,
            dt_min: self.dt_min,
            dt_max: self.dt_max,
            alpha: self.alpha,
            kernel: i64::from(self.kernel),
            controller: self.controller,
            events: match self.controller {
                Controller::Events(events) => Some(events as i64),
                _ => None,
            },
        }
    }

    /// Checks every rule of SPEC.md section 2; the first broken one is reported.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, value) in [("width", self.width), ("height", self.height)] {
            if sensor_side(i64::from(value)).is_none() {
                return Err(invalid(name, SENSOR_SIDE, value));
            }
        }
        if self.patch_size < 1 {
            return Err(invalid("patch_size", "must be >= 1", self.patch_size));
        }
        let (rows, cols) = self.grid_shape();
        if rows * cols > MAX_PATCHES {
            return Err(invalid(
                "patch_size",
                format!(
                    "must leave at most {MAX_PATCHES} patches (2^24) on the sensor, since each holds \
                     about 150 bytes of state and every window 16 bytes per patch; use a larger \
                     patch_size (this one gives {rows} x {cols} on {} x {})",
                    self.width, self.height
                ),
                self.patch_size,
            ));
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0) {
            return Err(invalid("gamma", "must be finite and > 0", self.gamma));
        }
        if self.t_ref < 1 {
            return Err(invalid("t_ref", "must be >= 1 (time units)", self.t_ref));
        }
        if self.dt_min < 1 {
            return Err(invalid("dt_min", "must be >= 1 (time units)", self.dt_min));
        }
        for (name, value) in [("t_ref", self.t_ref), ("dt_min", self.dt_min), ("dt_max", self.dt_max)] {
            if value > MAX_SPAN {
                return Err(invalid(name, "must be <= 2^61 time units, so that no tick can overflow", value));
            }
        }
        if self.dt_max < self.dt_min {
            return Err(invalid("dt_max", format!("must be >= dt_min ({})", self.dt_min), self.dt_max));
        }
        // `alpha > 0.0` is false for NaN, so NaN is refused here too.
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(invalid("alpha", "must satisfy 0 < alpha <= 1", self.alpha));
        }
        if self.kernel < 1 || self.kernel.is_multiple_of(2) {
            return Err(invalid("kernel", "must be odd and >= 1 (1 = no spatial smoothing)", self.kernel));
        }
        let side = u128::from(self.kernel) * u128::from(self.patch_size);
        if self.t_ref as u128 * side * side > EXACT_PRODUCT_LIMIT {
            return Err(invalid(
                "t_ref",
                format!(
                    "must satisfy t_ref * (kernel * patch_size)^2 <= 2^53 so densities stay exact \
                     (kernel {}, patch_size {}); lower t_ref, kernel or patch_size",
                    self.kernel, self.patch_size
                ),
                self.t_ref,
            ));
        }
        Ok(())
    }

    /// `(gy, gx)`: patch rows and columns, `ceil(height / s)` by `ceil(width / s)`.
    pub fn grid_shape(&self) -> (usize, usize) {
        let s = self.patch_size;
        (self.height.div_ceil(s) as usize, self.width.div_ceil(s) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_grid_rounds_up() {
        let cfg = Config::new(30, 22).unwrap();
        assert_eq!(cfg.grid_shape(), (6, 8));
    }

    #[test]
    fn each_rule_names_its_parameter() {
        let base = Config::new(64, 48).unwrap();
        let cases: Vec<(Config, &str)> = vec![
            (Config { width: 0, ..base.clone() }, "width"),
            (Config { height: 70_000, ..base.clone() }, "height"),
            (Config { patch_size: 0, ..base.clone() }, "patch_size"),
            (Config { gamma: f64::NAN, ..base.clone() }, "gamma"),
            (Config { gamma: 0.0, ..base.clone() }, "gamma"),
            (Config { t_ref: 0, ..base.clone() }, "t_ref"),
            (Config { dt_min: 0, ..base.clone() }, "dt_min"),
            (Config { dt_max: 999, ..base.clone() }, "dt_max"),
            (Config { alpha: 0.0, ..base.clone() }, "alpha"),
            (Config { alpha: 1.5, ..base.clone() }, "alpha"),
            (Config { kernel: 2, ..base.clone() }, "kernel"),
            (Config { t_ref: 1 << 50, ..base.clone() }, "t_ref"),
            (Config { width: 65_535, height: 65_535, ..base.clone() }, "patch_size"),
        ];
        for (cfg, name) in cases {
            let err = cfg.validate().unwrap_err();
            assert_eq!(err.name, name);
            assert!(err.to_string().starts_with(name));
        }
    }

    /// Every entry point taking a thread count refuses one past the most, before it starts any.
    #[test]
    fn thread_counts_past_the_most_are_refused_by_every_entry_point() {
        use crate::{frames, EventsView, FrameStream, Partitioner, Representation};
        let config = Config::new(64, 48).unwrap();
        let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
        let events = EventsView::from_slices(&x, &y, &t, &p);
        for threads in [MOST_THREADS + 1, 40_000, usize::MAX] {
            let refused = threads_for(threads).unwrap_err();
            assert_eq!(refused.to_string(), format!("threads must be at most 256 (0 for one per core), got {threads}"));
            assert_eq!(Partitioner::with_threads(config.clone(), None, threads).unwrap_err(), refused);
            let stream = FrameStream::with_threads(
                config.clone(),
                None,
                Representation::Count,
                None,
                (threads, crate::FrameDtype::Float32),
            );
            assert!(stream.is_err_and(|error| error.to_string() == refused.to_string()));
            let rendered = frames(&config, None, &events, Representation::Count, None, threads);
            assert!(rendered.is_err_and(|error| error.to_string() == refused.to_string()));
        }
        assert_eq!(Partitioner::with_threads(config, None, MOST_THREADS).unwrap().threads(), 1, "fewer patches");
    }
}
