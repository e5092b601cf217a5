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

/// What a controller estimates online about the plant, and an estimate that left its
/// plausible range: the workspace's one estimates type (`ehs-telemetry`), which the
/// control thread's record, `ehsctl status`, the recordings and the simulator carry.
pub use ehs_telemetry::{Estimates, Implausible};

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
