//! The `[bus.ids]` section: the CAN ID of every stream.

use serde::{Deserialize, Serialize};

use crate::stream::Stream;

/// Largest standard (11-bit) CAN identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// Standard CAN IDs of the streams (`[bus.ids]`). Lower ID = higher priority.
///
/// These are node id 1's; another joint's per-node streams are offset from
/// them (`ProtocolConfig::for_node`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MessageIds {
    /// Default 0x010.
    pub estop_button: u16,
    /// Default 0x011.
    pub estop_operator: u16,
    /// Default 0x012.
    pub estop_controller: u16,
    /// Default 0x013.
    pub estop_joint: u16,
    /// Default 0x081.
    pub emergency_controller: u16,
    /// Default 0x082.
    pub emergency_joint: u16,
    /// Default 0x100.
    pub valve_command: u16,
    /// Default 0x101.
    pub sensor: u16,
    /// Default 0x701.
    pub heartbeat_controller: u16,
    /// Default 0x702.
    pub heartbeat_joint: u16,
}

impl Default for MessageIds {
    fn default() -> Self {
        Self {
            estop_button: 0x010,
            estop_operator: 0x011,
            estop_controller: 0x012,
            estop_joint: 0x013,
            emergency_controller: 0x081,
            emergency_joint: 0x082,
            valve_command: 0x100,
            sensor: 0x101,
            heartbeat_controller: 0x701,
            heartbeat_joint: 0x702,
        }
    }
}

impl MessageIds {
    /// The ID field of `stream`.
    pub(super) fn get_mut(&mut self, stream: Stream) -> &mut u16 {
        match stream {
            Stream::EStopButton => &mut self.estop_button,
            Stream::EStopOperator => &mut self.estop_operator,
            Stream::EStopController => &mut self.estop_controller,
            Stream::EStopJoint => &mut self.estop_joint,
            Stream::EmergencyController => &mut self.emergency_controller,
            Stream::EmergencyJoint => &mut self.emergency_joint,
            Stream::ValveCommand => &mut self.valve_command,
            Stream::Sensor => &mut self.sensor,
            Stream::HeartbeatController => &mut self.heartbeat_controller,
            Stream::HeartbeatJoint => &mut self.heartbeat_joint,
        }
    }
}
