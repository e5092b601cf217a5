//! Phase 7: the period's telemetry record.

use ehs_can::CanBus;
use ehs_control::Measurement;

use super::{Core, Timing};
use crate::telemetry::{CycleRecord, StateCode};

impl<B: CanBus> Core<B> {
    /// The record of the period that measured `y`, commanded `current` and whose newest
    /// sensor frame was `sensor_age_s` old.
    pub(super) fn record(
        &self,
        timing: &Timing,
        y: &Measurement,
        current: f64,
        sensor_age_s: f64,
    ) -> CycleRecord {
        let state = self.machine.state();
        CycleRecord {
            cycle: self.cycle,
            t_s: timing.now_s,
            state: StateCode::from(&state),
            fault_code: state.latched().map_or(0, |f| f.kind.code()),
            fault_value: state.latched().map_or(f64::NAN, |f| f.value),
            theta_meas_rad: y.theta_rad,
            theta_true_rad: self.truth.as_ref().map_or(f64::NAN, |t| t.load()),
            theta_used_rad: self.controller.state_used().theta_rad,
            ref_rad: self.last_reference.pos_rad,
            current_a: current,
            pl_pa: y.pl_pa.unwrap_or(f64::NAN),
            divergence_rad: self.controller.divergence().theta_rad,
            estimates: self.controller.estimates().into(),
            sensor_age_s,
            latency_s: timing.latency_s,
            exec_s: timing.exec_s,
            overruns: timing.overruns,
            consecutive_missed: timing.consecutive_overruns,
            rejected_frames: u32::try_from(self.link.rx_totals().bad_crc).unwrap_or(u32::MAX),
        }
    }
}
