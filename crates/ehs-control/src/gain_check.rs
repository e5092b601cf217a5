//! A check of controller settings before they drive a joint: a short closed-loop run of
//! the new law on the controller's own model (with its dead time and the CAN sensor's
//! resolution), from the joint's present angle, through a small smooth step. Settings
//! that let the angle run away, drive the valve into its limit or make its current
//! chatter are refused with the figure that fails. Runs off the control thread (it
//! allocates and takes about a millisecond).

use ehs_model::{DeadTime, Plant, PlantParams, PlantState};
use ehs_trajectory::{Shape, Step, Steps, Trajectory};

use crate::params::ControllerParams;
use crate::{Measurement, build};

/// The step the check runs, rad (a small move, inside any soft band).
const STEP_RAD: f64 = 0.05;
/// Its transition, s.
const TRANSITION_S: f64 = 0.3;
/// Simulated time, s.
const DURATION_S: f64 = 1.2;
/// Largest tracking error accepted, rad (5.7 deg for a 2.9 deg step).
const ERROR_MAX_RAD: f64 = 0.1;
/// Largest share of the run with the current at its limit.
const SATURATED_MAX: f64 = 0.02;
/// Largest total variation of the current per second, in rated currents per second:
/// the default gains move it about 0.1 rated currents per second on this step, a
/// law that chatters (`phi = 0`, the paper's sgn) over a hundred.
const TV_MAX_RATED_PER_S: f64 = 20.0;
/// Sensor resolution of the CAN frame, rad and Pa.
const ANGLE_RESOLUTION_RAD: f64 = 1e-4;
const PRESSURE_RESOLUTION_PA: f64 = 1e3;

/// What the check measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GainReport {
    /// Peak |true angle - reference|, rad.
    pub peak_error_rad: f64,
    /// Share of the run with the current at its limit.
    pub saturated: f64,
    /// Total variation of the current per second, in rated currents per second.
    pub tv_rated_per_s: f64,
}

/// Why settings were refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GainRefusal {
    /// The state left any bound (or became NaN).
    Diverges,
    /// The tracking error passed [`ERROR_MAX_RAD`].
    Error(GainReport),
    /// The current sat at its limit too long.
    Saturates(GainReport),
    /// The current chatters.
    Chatters(GainReport),
}

impl std::fmt::Display for GainRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Diverges => write!(f, "the loop diverges on the controller's own model"),
            Self::Error(r) => write!(
                f,
                "a {:.1} deg step on the controller's own model leaves a {:.1} deg error (at most {:.1})",
                STEP_RAD.to_degrees(),
                r.peak_error_rad.to_degrees(),
                ERROR_MAX_RAD.to_degrees()
            ),
            Self::Saturates(r) => write!(
                f,
                "the valve current sits at its limit {:.0} % of a small step on the controller's own model (at most {:.0} %)",
                100.0 * r.saturated,
                100.0 * SATURATED_MAX
            ),
            Self::Chatters(r) => write!(
                f,
                "the valve current chatters on the controller's own model: it moves {:.0} rated currents per second (at most {TV_MAX_RATED_PER_S})",
                r.tv_rated_per_s
            ),
        }
    }
}

/// Runs `params` on the model `plant` (its `dead_time_s` the controller's) from rest at
/// `theta_rad` through a small step; refuses settings that would destabilise a joint.
pub fn check_gains(
    params: &ControllerParams,
    plant: &PlantParams,
    theta_rad: f64,
) -> Result<GainReport, GainRefusal> {
    let period = params.period_s;
    let d = plant.derived();
    let target = theta_rad + if theta_rad > 0.5 { -STEP_RAD } else { STEP_RAD };
    let step = Steps::new(
        theta_rad,
        [Step {
            time_s: 0.1,
            target_rad: target,
        }],
        TRANSITION_S,
        Shape::Septic,
        0.5,
    )
    .map_err(|_| GainRefusal::Diverges)?;
    let start = PlantState {
        theta_rad,
        pl_pa: d.load_torque_nm(theta_rad, 0.0) / d.a1r,
        ..PlantState::default()
    };
    let mut model = Plant::new(plant);
    model.set_state(start);
    let mut delay = DeadTime::from_seconds(plant.dead_time_s, period, start);
    let mut controller = build(params, plant);
    controller.reset(&Measurement {
        theta_rad,
        pl_pa: Some(start.pl_pa),
        applied_current_a: 0.0,
    });
    let steps = (DURATION_S / period) as usize;
    let (mut applied, mut previous, mut tv, mut saturated, mut peak) = (0.0, 0.0, 0.0, 0, 0.0f64);
    for k in 0..steps {
        let t = k as f64 * period;
        let truth = model.state();
        if !truth.is_finite() || truth.theta_rad.abs() > std::f64::consts::PI {
            return Err(GainRefusal::Diverges);
        }
        let seen = delay.push(truth);
        let quantise = |x: f64, q: f64| (x / q).round() * q;
        let y = Measurement {
            theta_rad: quantise(seen.theta_rad, ANGLE_RESOLUTION_RAD),
            pl_pa: Some(quantise(seen.pl_pa, PRESSURE_RESOLUTION_PA)),
            applied_current_a: applied,
        };
        let r = step.sample(t);
        applied = d.saturate_current(controller.step(&y, &r));
        if k > 0 {
            tv += (applied - previous).abs();
        }
        previous = applied;
        if applied.abs() >= 0.999 * d.current_limit {
            saturated += 1;
        }
        peak = peak.max((truth.theta_rad - r.pos_rad).abs());
        model.advance(applied, 0.0, period);
    }
    let report = GainReport {
        peak_error_rad: peak,
        saturated: saturated as f64 / steps as f64,
        tv_rated_per_s: tv / plant.rated_current / DURATION_S,
    };
    if report.peak_error_rad > ERROR_MAX_RAD {
        Err(GainRefusal::Error(report))
    } else if report.saturated > SATURATED_MAX {
        Err(GainRefusal::Saturates(report))
    } else if report.tv_rated_per_s > TV_MAX_RATED_PER_S {
        Err(GainRefusal::Chatters(report))
    } else {
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::SmcGains;

    fn at_delay(dead_time_s: f64) -> PlantParams {
        PlantParams {
            dead_time_s,
            ..PlantParams::default()
        }
    }

    fn with_gains(smc: SmcGains) -> ControllerParams {
        ControllerParams {
            smc,
            ..ControllerParams::default()
        }
    }

    #[test]
    fn the_default_and_the_conservative_gains_pass() {
        for gains in [
            SmcGains::default(),
            SmcGains {
                lambda1: 1600.0,
                lambda2: 80.0,
                ..SmcGains::default()
            },
        ] {
            for delay in [0.0, 0.1] {
                let r = check_gains(&with_gains(gains), &at_delay(delay), 0.2);
                assert!(r.is_ok(), "{gains:?} at {delay}: {r:?}");
            }
        }
    }

    #[test]
    fn destabilising_gains_are_refused_with_a_reason() {
        let wild = SmcGains {
            lambda1: 1e8,
            lambda2: 1e5,
            K: 1e8,
            phi: 0.0,
        };
        let e = check_gains(&with_gains(wild), &at_delay(0.1), 0.2).unwrap_err();
        assert!(matches!(e, GainRefusal::Saturates(_)), "{e:?}");
        assert!(e.to_string().contains("controller's own model"), "{e}");
        // The paper's sgn at 1 kHz: bounded, but a valve chattering at 500 Hz.
        let sgn = SmcGains {
            phi: 0.0,
            ..SmcGains::default()
        };
        let e = check_gains(&with_gains(sgn), &at_delay(0.1), 0.2).unwrap_err();
        assert!(
            matches!(e, GainRefusal::Chatters(r) if r.tv_rated_per_s > 100.0),
            "{e:?}"
        );
    }
}
