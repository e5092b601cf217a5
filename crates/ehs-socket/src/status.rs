//! The payloads of `status` and of the telemetry stream (see `docs/ehsctl.md`).

use ehs_telemetry::{Estimates, StateCode, nan, nan_if_null};
use serde::{Deserialize, Serialize};

/// One telemetry sample as `telemetry` streams it, generated from the one table of the
/// telemetry's fields (`ehs_telemetry::telemetry_fields!`).
pub use ehs_telemetry::TelemetryLine;

/// A latched fault as reported by `status`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultInfo {
    /// The joint it latched on (its name; empty from a daemon before schema 4).
    #[serde(default)]
    pub joint: String,
    /// The stable fault code, e.g. 302 (shown as `E302`).
    pub code: u16,
    /// The fault kind's name, e.g. `VelocityLimit`.
    pub kind: String,
    /// IEC 60204-1 stop category: 0 (energy removed at once) or 1 (controlled ramp).
    pub category: u8,
    /// One-line reason, e.g. "joint speed beyond its limit".
    pub reason: String,
    /// The offending value in SI units (rad, rad/s, Pa, N m, s or a count); None
    /// (JSON `null`) where no single value applies.
    pub value: Option<f64>,
}

/// Percentiles of a timing histogram, microseconds: the daemon's one latency type
/// (`ehs_telemetry::Percentiles`, the same JSON in the summary, the selftest and the
/// recording's `/latency`).
pub use ehs_telemetry::Percentiles;

/// The payload of a status response. Measurements that are unavailable (no valid
/// sensor frame yet) are NaN, carried as JSON `null`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// Safety state: `disabled`, `arming`, `armed`, `running`, `holding`, `stopping`,
    /// `faulted` or `e-stopped`.
    pub state: StateCode,
    /// The latched fault while `faulted` or `e-stopped`.
    pub fault: Option<FaultInfo>,
    /// True while the daemon runs with reduced guarantees (for example without
    /// real-time priority); its log says why.
    pub degraded: bool,
    /// Time since the daemon started, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub uptime_s: f64,
    /// Control cycles run since start.
    pub cycles: u64,
    /// Control cycles that missed their deadline since start.
    pub overruns: u64,
    /// The selected trajectory: `sine`, `step`, `gait` or the CSV file's path.
    pub trajectory: String,
    /// The configuration file in use.
    pub config_path: String,
    /// When the configuration was last reloaded (as the daemon formats it, RFC 3339
    /// recommended); None if never since start.
    pub last_reload: Option<String>,
    /// Control-thread wake-up latency (actual minus scheduled wake-up), µs.
    pub wakeup_latency_us: Percentiles,
    /// Control-cycle execution time, µs.
    pub exec_time_us: Percentiles,
    /// Measured joint angle, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub theta_deg: f64,
    /// Reference joint angle, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub ref_deg: f64,
    /// Commanded valve current, mA.
    #[serde(deserialize_with = "nan_if_null")]
    pub current_ma: f64,
    /// The Smith predictor's measured-minus-model angle gap, degrees (NaN from a daemon
    /// that does not report it).
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub divergence_deg: f64,
    /// The controller's online estimates of the plant: the ones it uses (the last
    /// plausible ones), NaN (JSON `null`) where it estimates nothing.
    #[serde(default)]
    pub estimates: Estimates,
    /// Warnings in force (no trip), e.g. the dead-time estimate outside its band.
    #[serde(default)]
    pub warnings: Vec<WarningInfo>,
    /// The `[limits]` in force, in the configuration file's units (None from a daemon
    /// that does not report them).
    #[serde(default)]
    pub limits: Option<ehs_safety::LimitsParams>,
    /// SHA-256 of the configuration file's text in force (as read at start or at the
    /// last reload that was applied), hex; empty from a daemon that does not report it.
    #[serde(default)]
    pub config_sha256: String,
    /// Every joint, in configuration order (the top-level angle, reference, current and
    /// estimates are the first joint's; `state` and `fault` the most severe joint's).
    #[serde(default)]
    pub joints: Vec<JointStatus>,
    /// Each CAN interface's worst-case load by the joints on it (docs/joints.md).
    #[serde(default)]
    pub buses: Vec<ehs_config::BusLoad>,
}

/// One joint in a status response (NaN, JSON `null`, where not measured yet).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointStatus {
    /// The joint's name (`[[joint]] name`; `hip` without joint tables).
    pub name: String,
    /// Its trajectory for the next start (as the top-level `trajectory`).
    #[serde(default)]
    pub trajectory: String,
    /// Its safety state.
    pub state: StateCode,
    /// Its latched fault.
    pub fault: Option<FaultInfo>,
    /// Its measured angle, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub theta_deg: f64,
    /// Its reference angle, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub ref_deg: f64,
    /// Measured minus reference, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub error_deg: f64,
    /// Its commanded valve current, mA.
    #[serde(deserialize_with = "nan_if_null")]
    pub current_ma: f64,
    /// Its controller's online estimates.
    #[serde(default)]
    pub estimates: Estimates,
}

/// A warning in force: something to look at that does not stop the joint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WarningInfo {
    /// The stable warning code, e.g. 201 (shown as `W201`).
    pub code: u16,
    /// The warning's name, e.g. `DeadTimeOutsideBand`.
    pub kind: String,
    /// One line with the values, e.g. "dead-time estimate 0.112 s is 0.012 s from
    /// \[plant\] dead_time_s 0.100 s (band 0.010 s)".
    pub message: String,
}
