//! Phase 7: the period's telemetry record (seconds as `f64` from here on).

use ehs_can::CanBus;

use super::{Core, Step, Timing};
use crate::telemetry::CycleRecord;

impl<B: CanBus> Core<B> {
    /// The record of the period timed by `timing`, whose inputs and command `step` holds
    /// (joint coordinates; the joint's index is 0, [`crate::joints::Joints`] sets its
    /// own).
    pub(crate) fn record(&self, timing: &Timing, step: &Step) -> CycleRecord {
        let state = self.machine.state();
        let (inputs, decision) = (&step.inputs, &step.decision);
        let y = &inputs.y;
        CycleRecord {
            cycle: self.cycle,
            joint: 0,
            t_s: timing.now.as_secs_f64(),
            state: state.code(),
            fault_code: state.latched().map_or(0, |f| f.kind.code()),
            fault_value: state.latched().map_or(f64::NAN, |f| f.value),
            theta_meas_rad: y.theta_rad,
            theta_true_rad: self
                .truth
                .as_ref()
                .map_or(f64::NAN, |t| self.cfg.mounting.joint_angle(t.load())),
            theta_used_rad: self.controller.state_used().theta_rad,
            ref_rad: self.reference.last.pos_rad,
            current_a: decision.current_a,
            pl_pa: y.pl_pa.unwrap_or(f64::NAN),
            divergence_rad: self.controller.divergence().theta_rad,
            estimates: self.controller.estimates(),
            sensor_age_s: inputs
                .sensor_age
                .map_or(f64::INFINITY, |age| age.as_secs_f64()),
            latency_s: timing.latency.as_secs_f64(),
            exec_s: timing.exec.as_secs_f64(),
            overruns: timing.overruns,
            consecutive_missed: timing.consecutive_overruns,
            rejected_frames: u32::try_from(self.link.rx_totals().bad_crc).unwrap_or(u32::MAX),
        }
    }
}
