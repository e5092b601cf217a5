//! The controller's online estimates as `ehsctl status` and the summary report them.

use ehs_ctl::OnlineEstimates;
use ehs_loop::estimates::EstimateRecord;

/// `e` as `ehsctl status` reports it.
pub fn online(e: &EstimateRecord) -> OnlineEstimates {
    OnlineEstimates {
        dead_time_s: e.dead_time_s,
        dead_time_at_limit: e.dead_time_at_limit,
        flow_gain_ratio: e.flow_gain_ratio,
        supply_mpa: e.supply_pa * 1e-6,
        inertia_kg_m2: e.inertia_kg_m2,
        damping_nm_s_rad: e.damping_nm_s_rad,
        gravity_torque_nm: e.gravity_torque_nm,
        external_torque_nm: e.external_torque_nm,
        implausible: e.implausible().map(|i| i.to_string()),
    }
}
