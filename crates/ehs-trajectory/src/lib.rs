//! Reference trajectories for the hip joint angle of `ehsd`.
//!
//! The sliding-mode law uses the reference angle and its first three time derivatives, so
//! every trajectory here has a continuous jerk (except [`Shape::MinimumJerk`], which is
//! offered for comparison and documents its jerk steps). A raw step never reaches the law:
//! steps are shaped by a polynomial transition.
//!
//! Units are SI throughout: seconds, radians and their derivatives. [`ReferenceParams`],
//! the `[reference]` section of the configuration, takes degrees at the boundary.
//!
//! [`Trajectory::sample`] is meant for the 1 kHz real-time thread: it does not allocate,
//! lock or do I/O. Everything that allocates (CSV loading, step lists) happens in the
//! constructors, at startup.
//!
//! Every constructor rejects angles beyond ±120 deg, shaped transitions and blends shorter
//! than one 1 kHz tick (1 ms), periodic references faster than 20 Hz and CSV samples less
//! than 1 µs apart, so that `sample` returns finite values for every finite `t_s >= 0`.
//!
//! What a path may demand of the joint is the caller's [`PathLimits`]: a CSV file is
//! checked against them while it is read and once it is built ([`CsvPath`]), the
//! excitation against their angle band ([`TrajectorySpec::build_within`]), and for a
//! joint every trajectory and the blend into it from any angle in the band against all
//! of them ([`TrajectorySpec::build_checked`], refusing with [`BeyondLimits`]). See
//! `docs/trajectories.md`.

mod blend;
mod csv_path;
mod csv_read;
mod demand;
mod error;
mod excitation;
mod extrema;
mod gait;
mod limits;
mod params;
mod pchip;
mod poly;
mod shape;
mod sine;
mod smooth;
mod spec;
mod steps;

pub use blend::Blend;
pub use csv_path::{CsvOptions, CsvPath};
pub use error::{Invalid, TrajectoryError};
pub use excitation::{
    EXCITATION_ACCELERATION_MAX_RAD_S2, EXCITATION_MIN_FREQUENCY_HZ, EXCITATION_VELOCITY_MAX_RAD_S,
    Excitation, ExcitationSettings,
};
pub use gait::Gait;
pub use limits::{BeyondLimits, PathLimit, PathLimits, Peaks};
pub use params::ReferenceParams;
pub use shape::Shape;
pub use sine::Sine;
pub use spec::TrajectorySpec;
pub use steps::{Step, Steps};

/// Largest |angle| any trajectory accepts, in degrees.
const MAX_ANGLE_DEG: f64 = 120.0;
/// [`MAX_ANGLE_DEG`] in radians, computed exactly as `f64::to_radians` does.
const MAX_ANGLE_RAD: f64 = MAX_ANGLE_DEG * (std::f64::consts::PI / 180.0);
/// Highest frequency of a periodic reference (sine, gait cadence), in hertz.
const MAX_FREQUENCY_HZ: f64 = 20.0;
/// Shortest shaped transition or blend: one tick of the 1 kHz loop. Anything shorter is a
/// step in disguise as far as the control law is concerned.
const MIN_TRANSITION_S: f64 = 1e-3;

/// Reference angle and its first three time derivatives (rad, rad/s, rad/s^2, rad/s^3).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefSample {
    /// Angle, rad.
    pub pos_rad: f64,
    /// Angular speed, rad/s.
    pub vel_rad_s: f64,
    /// Angular acceleration, rad/s^2.
    pub acc_rad_s2: f64,
    /// Angular jerk, rad/s^3.
    pub jerk_rad_s3: f64,
}

impl RefSample {
    /// The joint held still at `pos_rad`.
    pub const fn at_rest(pos_rad: f64) -> Self {
        Self {
            pos_rad,
            vel_rad_s: 0.0,
            acc_rad_s2: 0.0,
            jerk_rad_s3: 0.0,
        }
    }
}

/// A reference trajectory for the joint angle.
///
/// `sample` must not allocate and must be cheap: it is called at 1 kHz on the real-time
/// thread. It is defined for every finite `t_s >= 0` (time since the trajectory started)
/// and holds the last value after the end; a negative or NaN `t_s` is treated as 0.
pub trait Trajectory: Send + Sync {
    /// Reference angle and its first three derivatives at `t_s` seconds.
    fn sample(&self, t_s: f64) -> RefSample;

    /// Natural length in seconds (one period, or the last transition plus its settle
    /// time), used as the simulator's default duration.
    fn nominal_duration_s(&self) -> f64;
}

impl<T: Trajectory + ?Sized> Trajectory for Box<T> {
    fn sample(&self, t_s: f64) -> RefSample {
        (**self).sample(t_s)
    }

    fn nominal_duration_s(&self) -> f64 {
        (**self).nominal_duration_s()
    }
}

/// `t_s` clamped to the trajectory's domain: negative and NaN become 0.
fn domain_time(t_s: f64) -> f64 {
    t_s.max(0.0)
}
