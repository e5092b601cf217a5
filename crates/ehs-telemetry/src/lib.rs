//! The telemetry's messages as the recorders and the live stream carry them: one control
//! period ([`Telemetry`]), an event ([`Event`]: a state change, a fault, an operator
//! command, a reload) and a run's latency statistics at its end ([`LatencyStats`]).
//!
//! Every field is named with its SI unit (`_rad`, `_a`, `_pa`, `_s`, `_us`, ...) or is a
//! count, a code or a ratio said so by its name. [`Telemetry`] is flat and numeric only
//! (state and fault as numeric codes), so that PlotJuggler plots it as it comes; a value
//! the source does not have (the true angle on a real joint, the daemon's latency in an
//! offline simulation, an estimate of a law without adaptation) is absent, never NaN. The
//! daemon (`ehsd`) and the offline simulator (`ehs-sim compare`) write the same messages,
//! so that a rig run and its simulation open side by side. Each type has a JSON schema
//! (`schemars::JsonSchema`), with the doc comments below as the fields' descriptions.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The version of these messages' layout, in every recording's metadata: a renamed,
/// removed or retyped field bumps it (an added optional field does not).
pub const SCHEMA_VERSION: u32 = 1;

/// `Some(x)` for a finite `x`, `None` for NaN and infinities (absent from the message).
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// One control period. `cycle` and `t_s` are always there; every other field only where
/// its source has it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Telemetry {
    /// Period number since the start of the run.
    pub cycle: u64,
    /// Time of the period since the start of the run, s: the daemon's control clock
    /// (simulated time on the sim backend), or the offline simulation's time.
    pub t_s: f64,
    /// Safety state: 0 disabled, 1 arming, 2 armed, 3 running, 4 holding, 5 stopping,
    /// 6 faulted, 7 e-stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_code: Option<u8>,
    /// Latched fault code (0: none; 101.. as `E101`..).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault_code: Option<u16>,
    /// The value that tripped the latched fault (SI units or a ratio).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault_value: Option<f64>,
    /// Reference angle, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ref_rad: Option<f64>,
    /// Measured angle, delayed by the plant's dead time, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_meas_rad: Option<f64>,
    /// True joint angle (simulated joints only), rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_true_rad: Option<f64>,
    /// Angle the control law acted on (the Smith predictor's), rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_used_rad: Option<f64>,
    /// Tracking error, true angle minus reference (simulated joints only), rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_rad: Option<f64>,
    /// The law's tracking error, angle acted on minus reference, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_used_rad: Option<f64>,
    /// Valve current commanded (applied, in the offline simulation), A.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub current_a: Option<f64>,
    /// Measured load pressure, Pa.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pl_pa: Option<f64>,
    /// True load pressure (simulated joints only), Pa.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pl_true_pa: Option<f64>,
    /// External torque applied to the simulated joint, N m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance_nm: Option<f64>,
    /// Smith predictor divergence, measured minus model, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub divergence_rad: Option<f64>,
    /// Online estimate: the dead time the predictor compensates, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_time_est_s: Option<f64>,
    /// Online estimate: flow gain relative to the model's (1: as configured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_gain_est_ratio: Option<f64>,
    /// Online estimate: supply pressure, Pa.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supply_est_pa: Option<f64>,
    /// Online estimate: inertia, kg m^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_est_kg_m2: Option<f64>,
    /// Online estimate: damping, N m s/rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_est_nm_s_rad: Option<f64>,
    /// Online estimate: gravity torque amplitude, N m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity_torque_est_nm: Option<f64>,
    /// Online estimate: constant external torque, N m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external_torque_est_nm: Option<f64>,
    /// 1 while the dead-time estimate sits at an end of its search span, else 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_time_at_limit: Option<u8>,
    /// The estimate outside its plausible range: 0 none, 1 flow gain, 2 supply, 3 inertia.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implausible_code: Option<u8>,
    /// That estimate relative to the model's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implausible_ratio: Option<f64>,
    /// Age of the newest valid sensor frame, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_age_s: Option<f64>,
    /// Wake-up latency of the control thread in this period, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_s: Option<f64>,
    /// Execution time of the previous period, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exec_s: Option<f64>,
    /// Deadlines missed since the last on-time period.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consecutive_missed: Option<u32>,
    /// Periods that overran their deadline since the start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overruns: Option<u64>,
    /// Received frames that failed the end-to-end check so far.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rejected_frames: Option<u32>,
}

/// What an [`Event`] reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The safety state changed (to a state that is not a fault).
    State,
    /// A fault or an e-stop latched.
    Fault,
    /// An operator command was accepted or refused.
    Command,
    /// The configuration was reloaded (or the reload refused).
    Reload,
    /// A telemetry sink failed and was stopped.
    Sink,
}

/// Something that happened at one instant of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Event {
    /// Time since the start of the run on the same clock as [`Telemetry::t_s`], s.
    pub t_s: f64,
    /// What happened.
    pub kind: EventKind,
    /// Safety state after it, as [`Telemetry::state_code`].
    pub state_code: u8,
    /// The same state by name (`disabled`, `arming`, ..., `e-stopped`).
    pub state: String,
    /// Latched fault code (0: none).
    pub fault_code: u16,
    /// What happened, in words (the log's line).
    pub text: String,
}

/// A run's timing at its end: the control thread's wake-up latency and execution time
/// (the percentiles absent when nothing was measured).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LatencyStats {
    /// Control periods run.
    pub cycles: u64,
    /// Periods whose work ended after the following deadline.
    pub overruns: u64,
    /// Deadlines skipped in total (an overrun skips one or more).
    pub missed_deadlines: u64,
    /// Wake-up latency, median, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wakeup_p50_us: Option<f64>,
    /// Wake-up latency, 99th percentile, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wakeup_p99_us: Option<f64>,
    /// Wake-up latency, 99.9th percentile, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wakeup_p999_us: Option<f64>,
    /// Wake-up latency, largest, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wakeup_max_us: Option<f64>,
    /// Execution time, median, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exec_p50_us: Option<f64>,
    /// Execution time, 99th percentile, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exec_p99_us: Option<f64>,
    /// Execution time, 99.9th percentile, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exec_p999_us: Option<f64>,
    /// Execution time, largest, us.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exec_max_us: Option<f64>,
}

#[cfg(test)]
mod tests;
