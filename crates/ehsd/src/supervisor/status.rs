//! What the supervisor reports from its records: the `ehsctl status` answer and the
//! streamed telemetry line.

use ehs_safety::{FaultKind, StopCategory};
use ehs_socket::{FaultInfo, JointStatus, Status};

use super::Daemon;
use ehs_loop::telemetry::CycleRecord;

impl Daemon {
    /// The status for the terminal and the log: one line per joint, each with its
    /// state, angle, reference and current (and, with several joints, its name).
    pub(super) fn status_lines(&self) -> Vec<String> {
        let degraded = if self.degraded { "  DEGRADED" } else { "" };
        let several = self.joints.len() > 1;
        self.joints
            .iter()
            .map(|joint| {
                let r = &joint.record.last;
                let name = if several {
                    format!("{:<8} ", joint.name())
                } else {
                    String::new()
                };
                format!(
                    "{name}{:<9} t {:7.2} s  angle {:7.2} deg  ref {:7.2} deg  current {:6.2} mA  latency {:5.1} us{degraded}",
                    r.state.name(),
                    r.t_s,
                    r.theta_meas_rad.to_degrees(),
                    r.ref_rad.to_degrees(),
                    r.current_a * 1e3,
                    r.latency_s * 1e6,
                )
            })
            .collect()
    }

    /// The most severe joint's newest record (the first joint's among equals).
    fn worst(&self) -> &CycleRecord {
        let mut worst = self.last();
        for joint in &self.joints {
            if joint.record.last.state.severity() > worst.state.severity() {
                worst = &joint.record.last;
            }
        }
        worst
    }

    /// The answer to `status`.
    pub(super) fn status(&self) -> Status {
        let r = self.last();
        Status {
            state: self.worst().state,
            fault: fault_info(
                self.worst(),
                self.names
                    .get(usize::from(self.worst().joint))
                    .map_or("", String::as_str),
            ),
            degraded: self.degraded,
            uptime_s: self.started.elapsed().as_secs_f64(),
            cycles: r.cycle,
            overruns: r.overruns,
            trajectory: self.joints[0].trajectory_name(),
            config_path: self.options.config_path.display().to_string(),
            last_reload: self.last_reload.clone(),
            wakeup_latency_us: self.rings.samples.latency(),
            exec_time_us: self.rings.samples.exec_time(),
            theta_deg: r.theta_meas_rad.to_degrees(),
            ref_deg: r.ref_rad.to_degrees(),
            current_ma: r.current_a * 1e3,
            divergence_deg: r.divergence_rad.to_degrees(),
            estimates: r.estimates,
            warnings: self
                .joints
                .iter()
                .flat_map(|j| j.record.warnings())
                .collect(),
            limits: Some(self.joints[0].view.limits),
            config_sha256: self.config_sha256.clone(),
            joints: self
                .joints
                .iter()
                .map(|j| {
                    let r = &j.record.last;
                    JointStatus {
                        name: j.name().to_owned(),
                        trajectory: j.trajectory_name(),
                        state: r.state,
                        fault: fault_info(r, j.name()),
                        theta_deg: r.theta_meas_rad.to_degrees(),
                        ref_deg: r.ref_rad.to_degrees(),
                        error_deg: (r.theta_meas_rad - r.ref_rad).to_degrees(),
                        current_ma: r.current_a * 1e3,
                        estimates: r.estimates,
                    }
                })
                .collect(),
            buses: self.config.bus_loads(),
        }
    }
}

/// The latched fault of `r` (a record of the joint `joint`), with the value that tripped
/// it.
fn fault_info(r: &CycleRecord, joint: &str) -> Option<FaultInfo> {
    let kind = FaultKind::from_code(r.fault_code)?;
    Some(FaultInfo {
        joint: joint.to_owned(),
        code: kind.code(),
        kind: format!("{kind:?}"),
        category: match kind.category() {
            StopCategory::Cat0 => 0,
            StopCategory::Cat1 => 1,
        },
        reason: kind.reason().into(),
        value: ehs_telemetry::finite(r.fault_value),
    })
}
