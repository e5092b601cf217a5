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
