//! The `--summary` document of a run, and the tracking error it reports.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;

use ehs_rt::{CycleCounters, Percentiles};
use ehs_telemetry::{Estimates, LatencyStats};
use serde::Serialize;

use super::sinks::SinkFailure;
use super::{Daemon, exit};
use ehs_loop::telemetry::StateCode;

/// One fault as the summary lists it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultEntry {
    /// The joint it came from (its `name`; `hip` without `[[joint]]` tables).
    pub joint: String,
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
/// 4: `joints` (one entry per joint), `command_skew_us`, a `joint` in every fault.
pub const SUMMARY_SCHEMA_VERSION: u32 = 4;

/// One joint in the summary.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct JointSummary {
    /// The joint's name.
    pub name: String,
    /// Its tracking error, RMS, deg (as the top-level `rmse_deg`).
    pub rmse_deg: Option<f64>,
    /// Its peak |error|, deg.
    pub max_abs_err_deg: Option<f64>,
    /// Its own faults (another joint's stop included).
    pub faults: Vec<FaultEntry>,
    /// Its state when the daemon stopped.
    pub final_state: StateCode,
    /// Its controller's online estimates when the daemon stopped.
    pub estimates: Estimates,
}

/// The `--summary` document.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RunSummary {
    /// [`SUMMARY_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Every joint, in configuration order.
    pub joints: Vec<JointSummary>,
    /// RMS of (true angle - reference) while running after the blend and the first
    /// second of the trajectory, deg, of the worst joint (`null` without a true angle, i.e. on a real joint:
    /// then the measured angle against the reference one dead time earlier).
    pub rmse_deg: Option<f64>,
    /// Peak |error| over the same window, deg, of the worst joint.
    pub max_abs_err_deg: Option<f64>,
    /// The spread of each period's valve commands, from the first joint's send to the
    /// last's (CLOCK_MONOTONIC), µs: `p50`, `p99`, `p999`, `max` (0 for one joint).
    pub command_skew_us: Percentiles,
    /// The run's timing: `cycles`, `overruns`, `missed_deadlines`, `wakeup_latency_us`,
    /// `exec_time_us` (µs), as the recording's `/latency`.
    #[serde(flatten)]
    pub latency: LatencyStats,
    /// The longest run of consecutive missed deadlines.
    pub worst_consecutive_missed: u32,
    /// The configured dead time the predictor compensates (the first joint's), s.
    pub dead_time_s: f64,
    /// Faults latched during the run, every joint's, in time order.
    pub faults: Vec<FaultEntry>,
    /// Largest |Smith predictor divergence| while running or holding, deg.
    pub max_abs_divergence_deg: Option<f64>,
    /// The first joint's controller's online estimates when the daemon stopped.
    pub estimates: Estimates,
    /// Warnings raised during the run.
    pub warnings: Vec<WarningEntry>,
    /// State when the daemon stopped: the most severe joint's.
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
        let joints: Vec<JointSummary> = self
            .joints
            .iter()
            .map(|j| JointSummary {
                name: j.name().to_owned(),
                rmse_deg: j.record.tracking().rms_deg(),
                max_abs_err_deg: j.record.tracking().peak_deg(),
                faults: j.record.faults().to_vec(),
                final_state: j.record.last.state,
                estimates: j.record.last.estimates,
            })
            .collect();
        let worst =
            |f: fn(&JointSummary) -> Option<f64>| joints.iter().filter_map(f).reduce(f64::max);
        let mut faults: Vec<FaultEntry> = joints.iter().flat_map(|j| j.faults.clone()).collect();
        faults.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        let first = &self.joints[0];
        RunSummary {
            schema_version: SUMMARY_SCHEMA_VERSION,
            rmse_deg: worst(|j| j.rmse_deg),
            max_abs_err_deg: worst(|j| j.max_abs_err_deg),
            command_skew_us: self.rings.samples.command_skew(),
            latency: latency_stats(counters, &self.rings.samples),
            worst_consecutive_missed: counters.worst_consecutive_missed,
            dead_time_s: first.view.plant.dead_time_s,
            faults,
            max_abs_divergence_deg: self
                .joints
                .iter()
                .filter_map(|j| j.record.divergence_peak_deg())
                .reduce(f64::max),
            estimates: first.record.last.estimates,
            warnings: self
                .joints
                .iter()
                .flat_map(|j| j.record.raised().to_vec())
                .collect(),
            joints,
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
