//! Control laws for the rotary electrohydraulic hip actuator: sliding mode control (SMC),
//! SMC with a Smith predictor (SMC-SP, the paper's scheme), PID with the same predictor
//! (PID-SP), and the Kalman estimator they use for speed. Every `step` is allocation-free.

mod adaptive;
mod controllers;
mod correction;
mod delay_gain;
mod estimator;
mod gain_check;
mod history;
mod mechanics;
mod params;
mod predictor;
mod ring;
mod smc;

pub use adaptive::AdaptivePredictor;
pub use controllers::{PidSp, Smc, SmcSp, build};
pub use correction::{CorrectionFilter, Gap};
pub use delay_gain::{DelayGain, DelayGainBank};
pub use estimator::{KalmanEstimator, Kinematics};
pub use gain_check::{GainRefusal, GainReport, check_gains};
pub use mechanics::{Mechanics, MechanicsEstimator};
pub use params::{
    AdaptationParams, ControllerKind, ControllerParams, EstimatorKind, EstimatorParams, PidGains,
    PredictorParams, SmcGains,
};
pub use predictor::SmithPredictor;
pub use smc::{LawOutput, SlidingModeLaw};

pub use ehs_model::PlantState;
pub use ehs_trajectory::RefSample;

/// What the controller receives each period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Measured joint angle (as old as the dead time), rad.
    pub theta_rad: f64,
    /// Measured load pressure P1 - eta*P2, Pa, if the pressure sensors are read.
    pub pl_pa: Option<f64>,
    /// The valve current actually applied over the previous period (after every limit), A.
    pub applied_current_a: f64,
}

/// An online estimate that left its plausible range: the joint is broken (a reversed,
/// stuck or disconnected valve, a lost link), not to be adapted to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Implausible {
    /// The valve's flow gain at no load (gain times the square root of the relative
    /// supply), relative to the model's.
    FlowGain(f64),
    /// The inertia, relative to the model's.
    Inertia(f64),
    /// The supply pressure, relative to the model's.
    Supply(f64),
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::FlowGain(g) => write!(f, "flow gain {g:.3} of the model's"),
            Self::Inertia(r) => write!(f, "inertia {r:.3} of the model's"),
            Self::Supply(r) => write!(f, "supply pressure {r:.3} of the model's"),
        }
    }
}

/// What a controller estimates online about the plant (NaN where it estimates nothing).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimates {
    /// The dead time it compensates, s.
    pub dead_time_s: f64,
    /// The flow gain, relative to the nominal model's (1: as configured).
    pub flow_gain: f64,
    /// The supply pressure, Pa.
    pub supply_pressure_pa: f64,
    /// Inertia, kg m^2.
    pub inertia_kg_m2: f64,
    /// Damping, N m s/rad.
    pub damping_nm_s_rad: f64,
    /// Gravity torque amplitude, N m.
    pub gravity_torque_nm: f64,
    /// Constant external torque, N m (positive towards positive angles).
    pub external_torque_nm: f64,
    /// The dead time estimate sits at an end of its search band: the true one may be
    /// beyond it.
    pub dead_time_at_limit: bool,
    /// An estimate outside its plausible range (the model in use keeps the last
    /// plausible one).
    pub implausible: Option<Implausible>,
}

impl Default for Estimates {
    fn default() -> Self {
        Self {
            dead_time_s: f64::NAN,
            flow_gain: f64::NAN,
            supply_pressure_pa: f64::NAN,
            inertia_kg_m2: f64::NAN,
            damping_nm_s_rad: f64::NAN,
            gravity_torque_nm: f64::NAN,
            external_torque_nm: f64::NAN,
            dead_time_at_limit: false,
            implausible: None,
        }
    }
}

/// A control law: one call per period, allocation-free.
pub trait Controller: Send {
    /// Computes the valve current (A, within the valve's limit) for this period.
    fn step(&mut self, y: &Measurement, r: &RefSample) -> f64;

    /// Re-seeds internal state (estimator, predictor history) from a measurement taken
    /// at rest, for a bumpless start.
    fn reset(&mut self, y: &Measurement);

    /// The state the law acted on in the last step (predicted or estimated).
    fn state_used(&self) -> PlantState;

    /// The predictor's unfiltered measured-minus-model gap (zero without a predictor).
    fn divergence(&self) -> PlantState {
        PlantState::default()
    }

    /// The online estimates of the plant (none by default).
    fn estimates(&self) -> Estimates {
        Estimates::default()
    }

    /// Applies new gains and filter settings at the next step, keeping internal state.
    fn retune(&mut self, params: &ControllerParams);

    /// The law's name (`smc`, `smc-sp`, `pid-sp`).
    fn name(&self) -> &'static str;
}
