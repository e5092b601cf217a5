//! What the supervisor keeps of a run for `status` and the summary: the newest record,
//! state changes and faults (logged), the dead-time warnings (logged once per
//! excursion), the tracking error and the predictor's peak divergence.

use ehs_config::Config;
use ehs_safety::FaultKind;
use ehs_socket::WarningInfo;
use tracing::{error, info, warn};

use super::summary::{FaultEntry, Tracking, WarningEntry};
use crate::estimate_watch::DeadTimeWatch;
use ehs_loop::telemetry::{CycleRecord, StateCode};

/// The run's record.
#[derive(Default)]
pub struct RunRecord {
    tracking: Tracking,
    running_since_s: Option<f64>,
    faults: Vec<FaultEntry>,
    watch: DeadTimeWatch,
    raised: Vec<WarningEntry>,
    divergence_peak_rad: Option<f64>,
    /// A timed run's end on the records' clock, s: the tracking error counts records up
    /// to it (the periods until the stop takes effect depend on the machine's speed).
    pub tracking_until_s: Option<f64>,
    /// The newest record.
    pub last: CycleRecord,
}

impl RunRecord {
    /// Takes one record: state changes (logged), the dead-time warnings, the divergence
    /// peak and the tracking error.
    pub fn add(&mut self, r: &CycleRecord, config: &Config, joints: &[String]) {
        self.watch_dead_time(r, config);
        if matches!(r.state, StateCode::Running | StateCode::Holding)
            && r.divergence_rad.is_finite()
        {
            let peak = self.divergence_peak_rad.unwrap_or(0.0);
            self.divergence_peak_rad = Some(peak.max(r.divergence_rad.abs()));
        }
        if r.state != self.last.state {
            let joint = config.joints().first().map_or("", |j| j.name.as_str());
            if r.state.latched() {
                error!(
                    joint,
                    code = r.fault_code,
                    state = r.state.name(),
                    "{}",
                    fault_line(r, joints)
                );
                self.faults.push(FaultEntry {
                    joint: joint.to_owned(),
                    t_s: r.t_s,
                    code: r.fault_code,
                    state: r.state,
                });
            } else {
                info!(joint, state = r.state.name(), "state");
            }
            self.running_since_s = (r.state == StateCode::Running).then_some(r.t_s);
        }
        if let Some(since) = self.running_since_s
            && r.state == StateCode::Running
            && r.t_s - since >= config.reference.blend_s.max(1.0)
            && self.tracking_until_s.is_none_or(|until| r.t_s <= until)
        {
            let e = if r.theta_true_rad.is_finite() {
                r.theta_true_rad - r.ref_rad
            } else {
                f64::NAN
            };
            self.tracking.add(e);
        }
        self.last = *r;
    }

    /// Logs the dead-time warnings that begin or end with `r`.
    fn watch_dead_time(&mut self, r: &CycleRecord, config: &Config) {
        let (nominal, band) = (config.plant.dead_time_s, config.safety.dead_time_band_s);
        for c in self.watch.update(r, nominal, band) {
            let code = c.warning.code();
            if c.began {
                let message = self.watch.message(c.warning, c.estimate_s);
                warn!(code, "W{code} {}: {message}", c.warning.name());
                self.raised.push(WarningEntry {
                    t_s: r.t_s,
                    code,
                    kind: c.warning.name().into(),
                    message,
                });
            } else {
                info!(
                    code,
                    "W{code} {} cleared: dead-time estimate {:.3} s",
                    c.warning.name(),
                    c.estimate_s
                );
            }
        }
    }

    /// The warnings in force.
    pub fn warnings(&self) -> Vec<WarningInfo> {
        self.watch.warnings()
    }

    /// The warnings raised so far, each excursion once.
    pub fn raised(&self) -> &[WarningEntry] {
        &self.raised
    }

    /// The largest |divergence| while driving so far, deg.
    pub fn divergence_peak_deg(&self) -> Option<f64> {
        self.divergence_peak_rad.map(f64::to_degrees)
    }

    /// The tracking error so far.
    pub fn tracking(&self) -> &Tracking {
        &self.tracking
    }

    /// The faults latched so far.
    pub fn faults(&self) -> &[FaultEntry] {
        &self.faults
    }
}

/// `E204 <reason> [value 1.51]: supply pressure 1.510 of the model's`: code, reason,
/// the value that tripped it, for an implausible estimate which one, and for another
/// joint's stop that joint's name (of `joints`, the names in configuration order).
pub(super) fn fault_line(r: &CycleRecord, joints: &[String]) -> String {
    let kind = FaultKind::from_code(r.fault_code);
    let mut line = format!(
        "E{} {}",
        r.fault_code,
        kind.map_or("unknown fault", |k| k.reason())
    );
    if r.fault_value.is_finite() {
        line.push_str(&format!(" [value {:.6}]", r.fault_value));
    }
    if kind == Some(FaultKind::EstimateImplausible)
        && let Some(i) = r.estimates.implausible
    {
        line.push_str(&format!(": {i}"));
    }
    if kind.is_some_and(FaultKind::is_other_joint)
        && let Some(name) = joint_at(joints, r.fault_value)
    {
        line.push_str(&format!(": joint \"{name}\" stopped"));
    }
    line
}

/// The name at the index `value` (a fault's value) of `joints`.
fn joint_at(joints: &[String], value: f64) -> Option<&str> {
    let index = (value.is_finite() && value >= 0.0).then_some(value)?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // checked above
    joints.get(index as usize).map(String::as_str)
}
