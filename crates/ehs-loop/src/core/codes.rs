//! Codes: the safety state as the node state of our frames, fault kinds as the
//! protocol's fault codes, emergency frame data.

use ehs_protocol::{FaultCode, NodeState};
use ehs_safety::{FaultKind, State};

/// The protocol's fault code for a fault kind (what the emergency and heartbeat frames
/// carry).
pub fn wire_fault_code(kind: FaultKind) -> FaultCode {
    match kind {
        FaultKind::SensorTimeout => FaultCode::CTRL_SENSOR_TIMEOUT,
        FaultKind::SensorImplausible => FaultCode::CTRL_SENSOR_IMPLAUSIBLE,
        FaultKind::SensorCorrupt => FaultCode::CTRL_SENSOR_CRC,
        FaultKind::JointHeartbeatLost => FaultCode::CTRL_HEARTBEAT_LOST,
        FaultKind::BusOff | FaultKind::BusErrorPassive => FaultCode::CTRL_BUS_FAULT,
        FaultKind::Overrun => FaultCode::CTRL_DEADLINE_MISS,
        // The protocol has no code of its own for an implausible model estimate: the
        // model's closest, with the daemon's own code (E204) in the emergency data.
        FaultKind::TrackingError
        | FaultKind::PredictorDivergence
        | FaultKind::EstimateImplausible => FaultCode::CTRL_TRACKING_ERROR,
        FaultKind::AngleLimit
        | FaultKind::VelocityLimit
        | FaultKind::PressureLimit
        | FaultKind::TorqueLimit => FaultCode::CTRL_LIMIT_TRIP,
        FaultKind::EStopOperator | FaultKind::EStopBus => FaultCode::CTRL_ESTOP,
        // Nor for another joint's stop: the daemon's code (E501, E502) in the data.
        FaultKind::JointFault
        | FaultKind::Shutdown
        | FaultKind::OtherJointControlledStop
        | FaultKind::OtherJointImmediateStop => FaultCode::NONE,
    }
}

/// The node state the controller reports for `s`: the one mapping of the reported
/// state ([`crate::telemetry::node_state`]).
pub(super) fn node_state(s: &State) -> NodeState {
    crate::telemetry::node_state(s.code())
}

/// Emergency frame data: the daemon's own fault code, little-endian, then zeros.
pub(super) fn fault_data(code: u16) -> [u8; 4] {
    let [a, b] = code.to_le_bytes();
    [a, b, 0, 0]
}
