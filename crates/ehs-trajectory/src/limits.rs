//! What a path demands of the joint ([`Peaks`]) and what the caller allows ([`PathLimits`]).

use crate::error::{Invalid, finite, positive};
use crate::{MAX_ANGLE_DEG, MAX_ANGLE_RAD};

/// Limits a loaded path must respect, given by the caller (usually from `[limits]`).
///
/// [`Default`] is the crate's own envelope: 5 rad/s (the default `[limits]
/// velocity_max_rad_s`), 60 rad/s^2 (about 64 % of what the nominal actuator gives the
/// nominal inertia against gravity, (117.8 - 23.5) N m / 1 kg m^2 = 94 rad/s^2), ±120 deg
/// and one hour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathLimits {
    /// Largest |speed| the path may demand, rad/s.
    pub velocity_max_rad_s: f64,
    /// Largest |acceleration| the path may demand, rad/s^2.
    pub acceleration_max_rad_s2: f64,
    /// Lowest angle the path may reach, rad (e.g. the soft limit).
    pub angle_min_rad: f64,
    /// Highest angle the path may reach, rad.
    pub angle_max_rad: f64,
    /// Longest path, s (after any time scaling); longer files are refused while they are
    /// read, before anything is built from them.
    pub max_duration_s: f64,
}

impl Default for PathLimits {
    fn default() -> Self {
        Self {
            velocity_max_rad_s: 5.0,
            acceleration_max_rad_s2: 60.0,
            angle_min_rad: -MAX_ANGLE_RAD,
            angle_max_rad: MAX_ANGLE_RAD,
            max_duration_s: 3600.0,
        }
    }
}

impl PathLimits {
    /// Checks that every limit is finite and positive, and the angle band non-empty and
    /// within ±120 deg. Keys are the field names.
    pub fn validate(&self) -> Result<(), Invalid> {
        positive("velocity_max_rad_s", self.velocity_max_rad_s)?;
        positive("acceleration_max_rad_s2", self.acceleration_max_rad_s2)?;
        positive("max_duration_s", self.max_duration_s)?;
        for (key, angle) in [
            ("angle_min_rad", self.angle_min_rad),
            ("angle_max_rad", self.angle_max_rad),
        ] {
            if finite(key, angle)?.abs() > MAX_ANGLE_RAD {
                return Err(Invalid::new(
                    key,
                    format!("must be within ±{MAX_ANGLE_DEG} deg, got {angle} rad"),
                ));
            }
        }
        if self.angle_min_rad >= self.angle_max_rad {
            return Err(Invalid::new(
                "angle_max_rad",
                format!(
                    "must be above angle_min_rad ({}), got {}",
                    self.angle_min_rad, self.angle_max_rad
                ),
            ));
        }
        Ok(())
    }
}

/// The extremes of a trajectory over its whole length, and where the speed and
/// acceleration peaks are.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Peaks {
    /// Lowest angle, rad.
    pub angle_min_rad: f64,
    /// Highest angle, rad.
    pub angle_max_rad: f64,
    /// Largest |speed|, rad/s.
    pub velocity_rad_s: f64,
    /// Time of the largest |speed|, s.
    pub velocity_at_s: f64,
    /// Largest |acceleration|, rad/s^2.
    pub acceleration_rad_s2: f64,
    /// Time of the largest |acceleration|, s.
    pub acceleration_at_s: f64,
}

impl Peaks {
    /// No extent yet: the identity of [`Peaks::include`].
    pub(crate) fn empty() -> Self {
        Self {
            angle_min_rad: f64::INFINITY,
            angle_max_rad: f64::NEG_INFINITY,
            ..Self::default()
        }
    }

    /// Adds the angle `pos_rad` (the angle range only).
    pub(crate) fn include_angle(&mut self, pos_rad: f64) {
        self.angle_min_rad = self.angle_min_rad.min(pos_rad);
        self.angle_max_rad = self.angle_max_rad.max(pos_rad);
    }

    /// Adds a speed `vel_rad_s` reached at `t_s`.
    pub(crate) fn include_velocity(&mut self, vel_rad_s: f64, t_s: f64) {
        if vel_rad_s.abs() > self.velocity_rad_s {
            self.velocity_rad_s = vel_rad_s.abs();
            self.velocity_at_s = t_s;
        }
    }

    /// Adds an acceleration `acc_rad_s2` reached at `t_s`.
    pub(crate) fn include_acceleration(&mut self, acc_rad_s2: f64, t_s: f64) {
        if acc_rad_s2.abs() > self.acceleration_rad_s2 {
            self.acceleration_rad_s2 = acc_rad_s2.abs();
            self.acceleration_at_s = t_s;
        }
    }

    /// The same path run `scale` times slower (`scale >= 1`).
    pub(crate) fn slowed(&self, scale: f64) -> Self {
        Self {
            velocity_rad_s: self.velocity_rad_s / scale,
            velocity_at_s: self.velocity_at_s * scale,
            acceleration_rad_s2: self.acceleration_rad_s2 / (scale * scale),
            acceleration_at_s: self.acceleration_at_s * scale,
            ..*self
        }
    }
}

/// One of the limits of [`PathLimits`] a trajectory can exceed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathLimit {
    /// [`PathLimits::angle_min_rad`].
    AngleMin,
    /// [`PathLimits::angle_max_rad`].
    AngleMax,
    /// [`PathLimits::velocity_max_rad_s`].
    Velocity,
    /// [`PathLimits::acceleration_max_rad_s2`].
    Acceleration,
}

impl PathLimit {
    /// Its name in messages without a configuration at hand: `angle_min`, `angle_max`,
    /// `velocity_max`, `acceleration_max`.
    pub fn name(self) -> &'static str {
        match self {
            Self::AngleMin => "angle_min",
            Self::AngleMax => "angle_max",
            Self::Velocity => "velocity_max",
            Self::Acceleration => "acceleration_max",
        }
    }

    /// Its value in `limits`, SI units.
    pub fn of(self, limits: &PathLimits) -> f64 {
        match self {
            Self::AngleMin => limits.angle_min_rad,
            Self::AngleMax => limits.angle_max_rad,
            Self::Velocity => limits.velocity_max_rad_s,
            Self::Acceleration => limits.acceleration_max_rad_s2,
        }
    }

    /// The unit messages give it in, and the factor from SI to that unit.
    fn unit(self) -> (&'static str, f64) {
        match self {
            Self::AngleMin | Self::AngleMax => ("deg", 180.0 / std::f64::consts::PI),
            Self::Velocity => ("rad/s", 1.0),
            Self::Acceleration => ("rad/s^2", 1.0),
        }
    }
}

/// A trajectory that demands more than its [`PathLimits`] allow: what, by how much, and
/// the `[reference]` key to change. Displayed as `key: reason`, the limit named by
/// [`PathLimit::name`]; [`BeyondLimits::reason`] names it as the caller's configuration
/// does.
#[derive(Clone, Debug, PartialEq)]
pub struct BeyondLimits {
    /// The `[reference]` key whose value makes the trajectory exceed the limit.
    pub key: &'static str,
    /// What exceeds it, e.g. `the sine` or `step target 2`.
    pub what: String,
    /// Which limit.
    pub limit: PathLimit,
    /// What the trajectory demands, SI units (an upper bound, exact where a closed form
    /// exists; see `docs/trajectories.md`).
    pub demand: f64,
    /// The limit's value, SI units.
    pub bound: f64,
    /// When, s from the trajectory's start (`None` for an angle it holds).
    pub at_s: Option<f64>,
}

impl BeyondLimits {
    /// Why the trajectory is refused, the limit named `limit_name` (e.g. a configuration
    /// key): `the sine reaches -70.00 deg at t = 0.750 s, below limit_name = -20 deg`.
    pub fn reason(&self, limit_name: &str) -> String {
        let (unit, factor) = self.limit.unit();
        let side = match self.limit {
            PathLimit::AngleMin => "below",
            _ => "above",
        };
        let at = self
            .at_s
            .map_or_else(String::new, |t| format!(" at t = {t:.3} s"));
        format!(
            "{} reaches {:.2} {unit}{at}, {side} {limit_name} = {} {unit}",
            self.what,
            self.demand * factor,
            short(self.bound * factor)
        )
    }
}

impl std::fmt::Display for BeyondLimits {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.reason(self.limit.name()))
    }
}

impl std::error::Error for BeyondLimits {}

/// `x` with at most 4 decimals and no trailing zeros (a limit as it was written: `-20`
/// rather than `-20.000000000000004`).
fn short(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}
