//! The latency summary: percentiles of the control thread's wake-up latency and
//! execution time, and a run's deadline counts.

use std::fmt;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::nan_if_null;

/// Percentiles of a set of durations, µs: the one latency type of every output (the
/// daemon's summary, `ehsctl status`, the selftest, the recording's `/latency`), in JSON
/// `{"p50", "p99", "p999", "max"}` under a name that carries the unit
/// (`wakeup_latency_us`). Zeros when nothing was measured; NaN is carried as `null`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Percentiles {
    /// Median, µs.
    #[serde(deserialize_with = "nan_if_null")]
    pub p50: f64,
    /// 99th percentile, µs.
    #[serde(deserialize_with = "nan_if_null")]
    pub p99: f64,
    /// 99.9th percentile, µs.
    #[serde(deserialize_with = "nan_if_null")]
    pub p999: f64,
    /// Largest value, µs.
    #[serde(deserialize_with = "nan_if_null")]
    pub max: f64,
}

impl fmt::Display for Percentiles {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us",
            self.p50, self.p99, self.p999, self.max
        )
    }
}

/// A run's timing: its deadline counts and the control thread's wake-up latency and
/// execution time. The recording's `/latency` message at the end of a run, and the same
/// keys in the daemon's `--summary`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LatencyStats {
    /// Control periods run.
    pub cycles: u64,
    /// Periods whose work ended after the following deadline.
    pub overruns: u64,
    /// Deadlines skipped in total (an overrun skips one or more).
    pub missed_deadlines: u64,
    /// Wake-up latency (actual minus scheduled wake-up), µs.
    pub wakeup_latency_us: Percentiles,
    /// Execution time per period, µs.
    pub exec_time_us: Percentiles,
}
