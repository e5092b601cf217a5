//! What the supervisor reports from its records: the `ehsctl status` answer and the
//! streamed telemetry line.

use ehs_safety::{FaultKind, StopCategory};
use ehs_socket::{FaultInfo, JointStatus, Status};

use super::Daemon;
use ehs_loop::telemetry::CycleRecord;

impl Daemon {
    /// A one-line status for the terminal and the systemd status (with several joints,
    /// each joint's state, angle, reference and current, by name).
    pub(super) fn status_line(&self) -> String {
        let r = self.last();
        let degraded = if self.degraded { "  DEGRADED" } else { "" };
        if let [joint] = self.joints.as_slice() {
            let r = &joint.record.last;
            return format!(
                "{:<9} t {:7.2} s  angle {:7.2} deg  ref {:7.2} deg  current {:6.2} mA  latency {:5.1} us{degraded}",
                r.state.name(),
                r.t_s,
                r.theta_meas_rad.to_degrees(),
                r.ref_rad.to_degrees(),
                r.current_a * 1e3,
                r.latency_s * 1e6,
            );
        }
        let joints: Vec<String> = self
            .joints
            .iter()
            .map(|j| {
                let r = &j.record.last;
                format!(
                    "{} {} angle {:.2} deg ref {:.2} deg current {:.2} mA",
                    j.name(),
                    r.state.name(),
                    r.theta_meas_rad.to_degrees(),
                    r.ref_rad.to_degrees(),
                    r.current_a * 1e3,
                )
            })
            .collect();
        format!(
            "{:<9} t {:7.2} s  {}  latency {:5.1} us{degraded}",
            self.state().name(),
            r.t_s,
            joints.join(" | "),
            r.latency_s * 1e6,
        )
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
