//! A period's record as the MCAP recording and the live stream carry it: the shared
//! telemetry message of `ehs-telemetry` (named with SI units, absent instead of NaN, the
//! state and the implausible estimate as numeric codes).

use ehs_telemetry::{Telemetry, finite};

use ehs_loop::telemetry::CycleRecord;

/// `r` as the telemetry message.
pub fn telemetry(r: &CycleRecord) -> Telemetry {
    let e = &r.estimates;
    // Only a law that estimates has the flags.
    let estimating = e.dead_time_s.is_finite();
    Telemetry {
        cycle: r.cycle,
        t_s: r.t_s,
        state_code: Some(r.state as u8),
        fault_code: Some(r.fault_code),
        fault_value: finite(r.fault_value),
        ref_rad: finite(r.ref_rad),
        theta_meas_rad: finite(r.theta_meas_rad),
        theta_true_rad: finite(r.theta_true_rad),
        theta_used_rad: finite(r.theta_used_rad),
        error_rad: finite(r.theta_true_rad - r.ref_rad),
        error_used_rad: finite(r.theta_used_rad - r.ref_rad),
        current_a: finite(r.current_a),
        pl_pa: finite(r.pl_pa),
        divergence_rad: finite(r.divergence_rad),
        dead_time_est_s: finite(e.dead_time_s),
        flow_gain_est_ratio: finite(e.flow_gain_ratio),
        supply_est_pa: finite(e.supply_pa),
        inertia_est_kg_m2: finite(e.inertia_kg_m2),
        damping_est_nm_s_rad: finite(e.damping_nm_s_rad),
        gravity_torque_est_nm: finite(e.gravity_torque_nm),
        external_torque_est_nm: finite(e.external_torque_nm),
        dead_time_at_limit: estimating.then_some(u8::from(e.dead_time_at_limit)),
        implausible_code: estimating.then_some(e.implausible as u8),
        implausible_ratio: finite(e.implausible_ratio),
        sensor_age_s: finite(r.sensor_age_s),
        latency_s: finite(r.latency_s),
        exec_s: finite(r.exec_s),
        consecutive_missed: Some(r.consecutive_missed),
        overruns: Some(r.overruns),
        rejected_frames: Some(r.rejected_frames),
        ..Telemetry::default()
    }
}
