//! The fixed-size record the control thread pushes every period into a wait-free ring
//! for the supervisor (logs, histograms, CSV, black box).

use ehs_protocol::NodeState;
use serde::Serialize;

use crate::estimates::Estimates;

/// The joint's run state as every output reports it (the record, `ehsctl status`, the
/// events, the CSV): the one reported state type, from `ehs_safety::State::code`.
pub use ehs_telemetry::StateCode;

/// The state a heartbeat of the CAN protocol sends for `state`: the protocol's own
/// encoding (`docs/protocol.md`, which merges disabled and armed into `Disarmed`),
/// derived from the reported state by this one function.
pub fn node_state(state: StateCode) -> NodeState {
    match state {
        StateCode::Disabled | StateCode::Armed => NodeState::Disarmed,
        StateCode::Arming => NodeState::Arming,
        StateCode::Running => NodeState::Running,
        StateCode::Holding => NodeState::Holding,
        StateCode::Stopping => NodeState::Stopping,
        StateCode::Faulted => NodeState::Fault,
        StateCode::EStopped => NodeState::EStop,
    }
}

/// One control period as the control thread saw it. `Copy`, fixed size, no heap.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CycleRecord {
    /// Cycle number since start.
    pub cycle: u64,
    /// The joint's index in the configuration's order (0 with one joint).
    pub joint: u8,
    /// Time since the daemon started, s.
    pub t_s: f64,
    /// Safety state.
    pub state: StateCode,
    /// Latched fault code (0: none).
    pub fault_code: u16,
    /// The value that tripped the latched fault, SI units or a ratio (NaN: none).
    pub fault_value: f64,
    /// Measured (delayed) angle, rad (NaN: no valid frame yet).
    pub theta_meas_rad: f64,
    /// True plant angle (a simulated joint's, through `Core::set_truth`; NaN on a real
    /// joint), rad.
    pub theta_true_rad: f64,
    /// Angle the law acted on (predicted), rad.
    pub theta_used_rad: f64,
    /// Reference angle, rad.
    pub ref_rad: f64,
    /// Valve current commanded, A.
    pub current_a: f64,
    /// Measured load pressure, Pa (NaN if not measured).
    pub pl_pa: f64,
    /// Predictor divergence (measured - model, unfiltered), rad.
    pub divergence_rad: f64,
    /// The controller's online plant estimates.
    pub estimates: Estimates,
    /// Age of the newest valid sensor frame, s.
    pub sensor_age_s: f64,
    /// Wake-up latency of this period, s.
    pub latency_s: f64,
    /// Execution time of the previous period, s.
    pub exec_s: f64,
    /// Periods that overran their deadline since start.
    pub overruns: u64,
    /// Deadlines missed in a row up to this period.
    pub consecutive_missed: u32,
    /// Received frames (all streams) that failed the E2E CRC check so far.
    pub rejected_frames: u32,
}

// Its telemetry message, CSV cells and `ehsctl telemetry` line, from the one table of
// fields (`ehs_telemetry::telemetry_fields!`).
ehs_telemetry::telemetry_fields!(ehs_telemetry::record_outputs, CycleRecord);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimates::Implausible;

    #[test]
    fn the_heartbeat_state_follows_the_reported_state() {
        let node: Vec<NodeState> = StateCode::ALL.into_iter().map(node_state).collect();
        assert_eq!(
            node,
            [
                NodeState::Disarmed,
                NodeState::Arming,
                NodeState::Disarmed,
                NodeState::Running,
                NodeState::Holding,
                NodeState::Stopping,
                NodeState::Fault,
                NodeState::EStop,
            ]
        );
    }

    #[test]
    fn the_message_carries_codes_and_leaves_out_what_is_not_there() {
        let r = CycleRecord {
            cycle: 4,
            t_s: 0.004,
            state: StateCode::Faulted,
            fault_code: 204,
            theta_meas_rad: f64::NAN,
            ref_rad: 0.1,
            theta_true_rad: 0.15,
            estimates: Estimates {
                dead_time_s: 0.1,
                implausible: Some(Implausible::Supply(1.5)),
                ..Estimates::default()
            },
            ..CycleRecord::default()
        };
        let m = r.message();
        assert_eq!((m.cycle, m.t_s), (4, 0.004));
        assert_eq!((m.state_code, m.fault_code), (Some(6), Some(204)));
        assert!((m.error_rad.unwrap() - 0.05).abs() < 1e-12);
        assert_eq!(m.theta_meas_rad, None, "NaN is absent");
        assert_eq!(
            (m.implausible_code, m.implausible_ratio),
            (Some(2), Some(1.5))
        );
        assert_eq!((m.pl_true_pa, m.disturbance_nm), (None, None));
        let line = r.line();
        assert_eq!(line.state, StateCode::Faulted);
        assert!((line.ref_deg - 0.1f64.to_degrees()).abs() < 1e-12);
        let mut cells = Vec::new();
        r.csv_cells(|c| cells.push(c.to_string()));
        assert_eq!(cells.len(), ehs_telemetry::csv_columns().count());
        assert_eq!(cells[..4], ["4", "0.004000", "faulted", "204"]);
        assert_eq!(cells[cells.len() - 2..], ["supply", "1.5000"]);
    }
}
