//! The `--summary` document of a run, and the tracking error it reports.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;

use ehs_rt::CycleCounters;
use ehs_telemetry::{Estimates, LatencyStats};
use serde::Serialize;

use super::sinks::SinkFailure;
use super::{Daemon, exit};
use ehs_loop::telemetry::StateCode;

/// One fault as the summary lists it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultEntry {
    /// Time since start, s.
    pub t_s: f64,
    /// Fault code.
    pub code: u16,
    /// The state it latched.
    pub state: StateCode,
}

/// A warning raised during the run (once per excursion).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WarningEntry {
    /// Time since start, s.
    pub t_s: f64,
    /// Warning code (201: shown as W201).
    pub code: u16,
    /// Its name.
    pub kind: String,
    /// The logged line, with the values.
    pub message: String,
}

/// The version of the `--summary` document (`schema_version`). 3: `estimates` is the
/// one estimates type (`supply_pa` in Pa, `implausible` as `{"estimate", "ratio"}`).
pub const SUMMARY_SCHEMA_VERSION: u32 = 3;

/// The `--summary` document.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RunSummary {
    /// [`SUMMARY_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// RMS of (true angle - reference) while running after the blend and the first
    /// second of the trajectory, deg (`null` without a true angle, i.e. on a real joint:
    /// then the measured angle against the reference one dead time earlier).
    pub rmse_deg: Option<f64>,
    /// Peak |error| over the same window, deg.
    pub max_abs_err_deg: Option<f64>,
    /// The run's timing: `cycles`, `overruns`, `missed_deadlines`, `wakeup_latency_us`,
    /// `exec_time_us` (µs), as the recording's `/latency`.
    #[serde(flatten)]
    pub latency: LatencyStats,
    /// The longest run of consecutive missed deadlines.
    pub worst_consecutive_missed: u32,
    /// The configured dead time the predictor compensates, s.
    pub dead_time_s: f64,
    /// Faults latched during the run.
    pub faults: Vec<FaultEntry>,
    /// Largest |Smith predictor divergence| while running or holding, deg.
    pub max_abs_divergence_deg: Option<f64>,
    /// The controller's online estimates when the daemon stopped.
    pub estimates: Estimates,
    /// Warnings raised during the run.
    pub warnings: Vec<WarningEntry>,
    /// State when the daemon stopped.
    pub final_state: StateCode,
    /// The start-up gate failed and the run was flagged degraded.
    pub degraded: bool,
    /// Telemetry records the supervisor could not keep up with.
    pub telemetry_dropped: u64,
    /// The telemetry sinks (CSV, black box, plots) that failed and were stopped, in one
    /// line (`null` while every sink worked).
    pub telemetry_error: Option<String>,
    /// The same, one entry per failed sink.
    pub sink_failures: Vec<SinkFailure>,
    /// What the sinks that report did (the MCAP recording, the UDP stream's counters, the
    /// disk cap), by name.
    pub sinks: BTreeMap<&'static str, serde_json::Value>,
}

impl RunSummary {
    /// The exit status of this run: [`exit::FAULTED`] if it ended with a latched fault
    /// or e-stop, else [`exit::SINK_LOST`] if a sink failed, else [`exit::CLEAN`].
    pub fn exit_status(&self) -> u8 {
        if self.final_state.latched() {
            exit::FAULTED
        } else if self.telemetry_error.is_some() {
            exit::SINK_LOST
        } else {
            exit::CLEAN
        }
    }
}

impl Daemon {
    /// The summary of the run that ended in `final_state` with the deadline `counters`.
    pub(super) fn summary(&self, counters: &CycleCounters, final_state: StateCode) -> RunSummary {
        let r = &self.record;
        RunSummary {
            schema_version: SUMMARY_SCHEMA_VERSION,
            rmse_deg: r.tracking().rms_deg(),
            max_abs_err_deg: r.tracking().peak_deg(),
            latency: latency_stats(counters, &self.rings.samples),
            worst_consecutive_missed: counters.worst_consecutive_missed,
            dead_time_s: self.config.plant.dead_time_s,
            faults: r.faults().to_vec(),
            max_abs_divergence_deg: r.divergence_peak_deg(),
            estimates: r.last.estimates,
            warnings: r.raised().to_vec(),
            final_state,
            degraded: self.degraded,
            telemetry_dropped: self.shared.telemetry_dropped.load(Ordering::Relaxed),
            telemetry_error: telemetry_error(self.sinks.failures()),
            sink_failures: self.sinks.failures().to_vec(),
            sinks: self.sinks.reports().clone(),
        }
    }
}

/// The failed sinks in one line: `telemetry CSV at 0.071 s: cannot write ...; ...`.
fn telemetry_error(failures: &[SinkFailure]) -> Option<String> {
    (!failures.is_empty()).then(|| {
        failures
            .iter()
            .map(|f| format!("{} at {:.3} s: {}", f.sink, f.t_s, f.error))
            .collect::<Vec<_>>()
            .join("; ")
    })
}

/// The run's timing, as the summary and the MCAP recording's `/latency` carry it.
pub(super) fn latency_stats(c: &CycleCounters, samples: &ehs_rt::SampleRecorder) -> LatencyStats {
    LatencyStats {
        cycles: c.cycles,
        overruns: c.overruns,
        missed_deadlines: c.missed_deadlines,
        wakeup_latency_us: samples.latency(),
        exec_time_us: samples.exec_time(),
    }
}

/// Error accumulation for the summary.
#[derive(Default)]
pub(crate) struct Tracking {
    sum_sq: f64,
    peak: f64,
    n: u64,
}

impl Tracking {
    pub(crate) fn add(&mut self, e_rad: f64) {
        if e_rad.is_finite() {
            self.sum_sq += e_rad * e_rad;
            self.peak = self.peak.max(e_rad.abs());
            self.n += 1;
        }
    }

    pub(crate) fn rms_deg(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt().to_degrees())
    }

    pub(crate) fn peak_deg(&self) -> Option<f64> {
        (self.n > 0).then(|| self.peak.to_degrees())
    }
}
