//! Pure sine reference.

use std::f64::consts::TAU;

use crate::demand::Demand;
use crate::error::{
    Invalid, angle_rad, angle_within_limit, cycle_fraction, finite, in_open_closed,
};
use crate::limits::Peaks;
use crate::{MAX_FREQUENCY_HZ, RefSample, Trajectory, TrajectoryError, domain_time};

/// `theta(t) = offset + amplitude * sin(2 pi f (t + phase / f))` with analytic derivatives;
/// without a phase ([`Sine::with_phase`]) `theta(0)` is the offset (the sine starts
/// mid-swing, at full velocity; wrap it in [`crate::Blend`] to start from rest).
#[derive(Clone, Debug, PartialEq)]
pub struct Sine {
    offset_rad: f64,
    amplitude_rad: f64,
    period_s: f64,
    omega_rad_s: f64,
    /// How far into its cycle the sine is at `t = 0`, s (in `[0, period_s)`).
    phase_s: f64,
}

impl Sine {
    /// A sine about `offset_rad` with `amplitude_rad >= 0` and `frequency_hz` in
    /// (0, 20]; `|offset| + amplitude` must stay within ±120 deg.
    pub fn new(
        offset_rad: f64,
        amplitude_rad: f64,
        frequency_hz: f64,
    ) -> Result<Self, TrajectoryError> {
        angle_rad("offset_rad", offset_rad)?;
        let amplitude_rad = finite("amplitude_rad", amplitude_rad)?;
        if amplitude_rad < 0.0 {
            return Err(Invalid::new(
                "amplitude_rad",
                format!("must be >= 0, got {amplitude_rad}"),
            )
            .into());
        }
        if !angle_within_limit(offset_rad.abs() + amplitude_rad) {
            return Err(Invalid::new(
                "amplitude_rad",
                format!(
                    "offset {offset_rad} ± amplitude {amplitude_rad} rad exceeds the 120 deg limit"
                ),
            )
            .into());
        }
        in_open_closed("frequency_hz", frequency_hz, MAX_FREQUENCY_HZ)?;
        Ok(Self {
            offset_rad,
            amplitude_rad,
            period_s: 1.0 / frequency_hz,
            omega_rad_s: TAU * frequency_hz,
            phase_s: 0.0,
        })
    }

    /// This sine shifted by `phase` of a cycle, in `[0, 1)`: it is at `t` where the
    /// unshifted one is at `t + phase / f` (0.5: half a cycle later, the opposite swing).
    pub fn with_phase(self, phase: f64) -> Result<Self, TrajectoryError> {
        let phase = cycle_fraction("phase", phase)?;
        Ok(Self {
            phase_s: phase * self.period_s,
            ..self
        })
    }

    /// The time in `[0, period_s)` at which the shifted sine is where the unshifted one is
    /// at `unshifted_s`.
    fn shifted(&self, unshifted_s: f64) -> f64 {
        (unshifted_s - self.phase_s).rem_euclid(self.period_s)
    }
}

impl Sine {
    /// Exactly: `offset ± amplitude`, peak speed `A w` (at phase 0), peak acceleration
    /// `A w^2` (a quarter period later), and the k-th derivative `A w^k`.
    pub(crate) fn demand(&self) -> Demand {
        let (a, w) = (self.amplitude_rad, self.omega_rad_s);
        Demand {
            peaks: Peaks {
                angle_min_rad: self.offset_rad - a,
                angle_max_rad: self.offset_rad + a,
                velocity_rad_s: a * w,
                velocity_at_s: self.shifted(0.0),
                acceleration_rad_s2: a * w * w,
                acceleration_at_s: self.shifted(self.period_s / 4.0),
            },
            derivatives: [1, 2, 3, 4].map(|k| a * w.powi(k)),
        }
    }
}

impl Trajectory for Sine {
    fn sample(&self, t_s: f64) -> RefSample {
        // Reduce to one period first (fmod is exact) so the phase stays accurate for long runs.
        let t_s = (domain_time(t_s) % self.period_s + self.phase_s) % self.period_s;
        let w = self.omega_rad_s;
        let a = self.amplitude_rad;
        let (s, c) = (w * t_s).sin_cos();
        RefSample {
            pos_rad: self.offset_rad + a * s,
            vel_rad_s: a * w * c,
            acc_rad_s2: -a * w * w * s,
            jerk_rad_s3: -a * w * w * w * c,
        }
    }

    fn nominal_duration_s(&self) -> f64 {
        self.period_s
    }
}
