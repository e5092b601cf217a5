//! The payloads of `status` and of the telemetry stream (see `docs/ehsctl.md`).

use serde::{Deserialize, Deserializer, Serialize};

/// Deserialises a number, or `null` (how JSON carries NaN) as NaN.
fn nan_if_null<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

/// A latched fault as reported by `status`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultInfo {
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
/// (`ehs_rt::Percentiles`, the same JSON in the summary and the selftest).
pub use ehs_rt::Percentiles as Summary;

/// The payload of a status response. Measurements that are unavailable (no valid
/// sensor frame yet) are NaN, carried as JSON `null`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// Safety state: `disabled`, `arming`, `armed`, `running`, `holding`, `stopping`,
    /// `faulted` or `e-stopped`.
    pub state: String,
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
    pub wakeup_latency_us: Summary,
    /// Control-cycle execution time, µs.
    pub exec_time_us: Summary,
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
    /// The controller's online estimates of the plant.
    #[serde(default)]
    pub estimates: OnlineEstimates,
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
}

/// The controller's online estimates of the plant as `status` reports them: the ones it
/// uses (the last plausible ones). NaN (JSON `null`) where it estimates nothing (a law
/// without adaptation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineEstimates {
    /// The dead time the predictor compensates, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub dead_time_s: f64,
    /// The dead-time estimate sits at an end of its search band (the true dead time
    /// may be beyond it).
    pub dead_time_at_limit: bool,
    /// The flow gain relative to the configured model's (1: as configured).
    #[serde(deserialize_with = "nan_if_null")]
    pub flow_gain_ratio: f64,
    /// Supply pressure, MPa.
    #[serde(deserialize_with = "nan_if_null")]
    pub supply_mpa: f64,
    /// Inertia, kg m^2.
    #[serde(deserialize_with = "nan_if_null")]
    pub inertia_kg_m2: f64,
    /// Viscous damping, N m s/rad.
    #[serde(deserialize_with = "nan_if_null")]
    pub damping_nm_s_rad: f64,
    /// Gravity torque amplitude, N m.
    #[serde(deserialize_with = "nan_if_null")]
    pub gravity_torque_nm: f64,
    /// Constant external torque (a push), N m, positive towards positive angles.
    #[serde(deserialize_with = "nan_if_null")]
    pub external_torque_nm: f64,
    /// An estimate outside its plausible range (never applied; a fault while
    /// running), e.g. "flow gain -0.830 of the model's"; None if all are plausible.
    pub implausible: Option<String>,
}

impl Default for OnlineEstimates {
    fn default() -> Self {
        Self {
            dead_time_s: f64::NAN,
            dead_time_at_limit: false,
            flow_gain_ratio: f64::NAN,
            supply_mpa: f64::NAN,
            inertia_kg_m2: f64::NAN,
            damping_nm_s_rad: f64::NAN,
            gravity_torque_nm: f64::NAN,
            external_torque_nm: f64::NAN,
            implausible: None,
        }
    }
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

fn nan() -> f64 {
    f64::NAN
}

/// One telemetry sample, streamed as a bare JSON object per line (no `ok` field).
/// Unavailable measurements are NaN, carried as JSON `null`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TelemetryLine {
    /// Time since the daemon started, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub t_s: f64,
    /// Safety state name (as in [`Status::state`]).
    pub state: String,
    /// Measured joint angle, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub theta_deg: f64,
    /// Reference joint angle, degrees.
    #[serde(deserialize_with = "nan_if_null")]
    pub ref_deg: f64,
    /// Commanded valve current, mA.
    #[serde(deserialize_with = "nan_if_null")]
    pub current_ma: f64,
    /// Load pressure (chamber pressure difference), MPa.
    #[serde(deserialize_with = "nan_if_null")]
    pub pl_mpa: f64,
    /// Wake-up latency of the cycle that produced this sample, µs.
    #[serde(deserialize_with = "nan_if_null")]
    pub latency_us: f64,
    /// Execution time of the cycle that produced this sample, µs.
    #[serde(deserialize_with = "nan_if_null")]
    pub exec_us: f64,
    /// The Smith predictor's measured-minus-model angle gap, degrees.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub divergence_deg: f64,
    /// The online dead-time estimate, s (NaN without one).
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub dead_time_est_s: f64,
}
