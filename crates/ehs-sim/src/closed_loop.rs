//! One closed-loop run: controller at the control period, plant with the dead time on its
//! measurement, and what a rig adds: measurement noise and an external torque.

use ehs_control::{ControllerParams, Estimates, Measurement, build};
use ehs_model::{FractionalDeadTime, Plant, PlantParams, PlantState};
use ehs_trajectory::Trajectory;

use crate::disturbance::Disturbance;
use crate::noise::NoiseSpec;

/// Everything that defines one run.
pub struct Case<'a> {
    /// The simulated (true) plant, possibly mismatched; its `dead_time_s` (any value,
    /// not only whole periods) is the delay on what the controller measures.
    pub plant: PlantParams,
    /// The controller's nominal model; its `dead_time_s` (whole periods) is the delay
    /// the predictor compensates.
    pub nominal: PlantParams,
    /// The controller.
    pub controller: ControllerParams,
    /// The reference.
    pub trajectory: &'a dyn Trajectory,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Noise on the measured angle and load pressure.
    pub noise: NoiseSpec,
    /// External torque on the joint.
    pub disturbance: &'a Disturbance,
    /// A slow change of the simulated plant's dead time about its `dead_time_s`.
    pub drift: DeadTimeDrift,
}

/// A sinusoidal drift of the simulated plant's dead time (a rig's transport delay moves
/// with bus load and temperature).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DeadTimeDrift {
    /// Amplitude, s (0: none).
    pub amplitude_s: f64,
    /// Period, s.
    pub period_s: f64,
}

impl DeadTimeDrift {
    /// The change at `t_s`, s.
    pub fn at(&self, t_s: f64) -> f64 {
        if self.amplitude_s == 0.0 || self.period_s <= 0.0 {
            0.0
        } else {
            self.amplitude_s * (std::f64::consts::TAU * t_s / self.period_s).sin()
        }
    }
}

/// One control period as recorded.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t_s: f64,
    /// Reference angle, rad.
    pub ref_rad: f64,
    /// True plant angle, rad.
    pub theta_true_rad: f64,
    /// Angle the controller received (delayed, quantised, noisy), rad.
    pub theta_meas_rad: f64,
    /// Angle the law acted on (predicted or estimated), rad.
    pub theta_used_rad: f64,
    /// Valve current applied over this period (after the valve's saturation), A.
    pub current_a: f64,
    /// Load pressure the controller received (delayed, quantised, noisy), Pa.
    pub pl_meas_pa: f64,
    /// True load pressure, Pa.
    pub pl_true_pa: f64,
    /// External torque on the joint over this period, N m.
    pub disturbance_nm: f64,
    /// The controller's online estimates (NaN where it has none).
    pub estimates: Estimates,
}

/// Why a run ended before its duration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Ran the whole duration.
    Completed,
    /// The state became non-finite or left any physical range (|theta| > 2 pi rad) at
    /// this time: the loop diverged.
    Diverged {
        /// Time of divergence, s.
        t_s: f64,
    },
}

/// Largest |angle| before a run is declared diverged, rad.
pub const DIVERGED_ANGLE_RAD: f64 = 2.0 * std::f64::consts::PI;

/// The load pressure that holds gravity at `theta_rad` at rest, Pa.
pub fn holding_pressure_pa(params: &PlantParams, theta_rad: f64) -> f64 {
    let d = params.derived();
    d.load_torque_nm(theta_rad, 0.0) / d.a1r
}

/// Runs `case`, calling `sink` once per control period. The plant starts at rest on the
/// reference's initial angle, holding gravity.
pub fn run(case: &Case<'_>, mut sink: impl FnMut(&Sample)) -> Outcome {
    let period = case.controller.period_s;
    let steps = (case.duration_s / period).round() as u64;
    let mut plant = Plant::new(&case.plant);
    let theta0 = case.trajectory.sample(0.0).pos_rad;
    let start = PlantState {
        theta_rad: theta0,
        omega_rad_s: 0.0,
        pl_pa: holding_pressure_pa(&case.plant, theta0),
        xv_m: 0.0,
    };
    plant.set_state(start);
    let base = case.plant.dead_time_s;
    let mut delay =
        FractionalDeadTime::with_room(base, base + case.drift.amplitude_s.abs(), period, start);
    let mut noise = case.noise.source();
    let mut controller = build(&case.controller, &case.nominal);
    let mut applied = 0.0;
    controller.reset(&Measurement {
        theta_rad: start.theta_rad,
        pl_pa: Some(start.pl_pa),
        applied_current_a: 0.0,
    });
    for k in 0..steps {
        let t = k as f64 * period;
        let truth = plant.state();
        if !truth.is_finite() || truth.theta_rad.abs() > DIVERGED_ANGLE_RAD {
            return Outcome::Diverged { t_s: t };
        }
        let (angle_noise, pressure_noise) = noise.next_pair();
        if case.drift.amplitude_s != 0.0 {
            delay.set_delay_s((base + case.drift.at(t)).max(0.0));
        }
        let delayed = delay.push(truth);
        let seen = case.plant.measured(&PlantState {
            theta_rad: delayed.theta_rad + angle_noise,
            pl_pa: delayed.pl_pa + pressure_noise,
            ..delayed
        });
        let y = Measurement {
            theta_rad: seen.theta_rad,
            pl_pa: Some(seen.pl_pa),
            applied_current_a: applied,
        };
        let r = case.trajectory.sample(t);
        let u = controller.step(&y, &r);
        applied = plant.coeffs().saturate_current(u);
        // Positive external torque pushes towards positive angles; the model's
        // disturbance adds to the load torque, which opposes them.
        let push_nm = case.disturbance.torque_nm(t);
        sink(&Sample {
            t_s: t,
            ref_rad: r.pos_rad,
            theta_true_rad: truth.theta_rad,
            theta_meas_rad: seen.theta_rad,
            theta_used_rad: controller.state_used().theta_rad,
            current_a: applied,
            pl_meas_pa: seen.pl_pa,
            pl_true_pa: truth.pl_pa,
            disturbance_nm: push_nm,
            estimates: controller.estimates(),
        });
        plant.advance(applied, -push_nm, period);
    }
    Outcome::Completed
}
