//! The `[bus.data_ids]` section: the E2E data ID list of every stream.

use serde::{Deserialize, Serialize};

use crate::stream::Stream;

/// A data ID list: entry `c` is appended to the CRC input of a frame whose
/// alive counter is `c`.
pub type DataIdList = [u8; 16];

/// E2E Profile 2 data ID lists of the streams (`[bus.data_ids]`).
///
/// These are node id 1's; another joint's per-node streams use these lists
/// XOR (node id - 1) (`ProtocolConfig::for_node`).
///
/// Defaults: one data ID per stream at every counter, 0x10 (estop_button)
/// through 0xA0 (heartbeat_joint) in field order. A constant list keeps the
/// CRC's Hamming distance 4: a flipped counter bit then does not also change
/// the data ID, so every 1-, 2- and 3-bit error is detected. Lists that vary
/// with the counter are allowed if they still catch every 1- and 2-bit
/// error (checked by `validate`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataIds {
    /// Default 0x10 at every counter.
    pub estop_button: DataIdList,
    /// Default 0x20 at every counter.
    pub estop_operator: DataIdList,
    /// Default 0x30 at every counter.
    pub estop_controller: DataIdList,
    /// Default 0x40 at every counter.
    pub estop_joint: DataIdList,
    /// Default 0x50 at every counter.
    pub emergency_controller: DataIdList,
    /// Default 0x60 at every counter.
    pub emergency_joint: DataIdList,
    /// Default 0x70 at every counter.
    pub valve_command: DataIdList,
    /// Default 0x80 at every counter.
    pub sensor: DataIdList,
    /// Default 0x90 at every counter.
    pub heartbeat_controller: DataIdList,
    /// Default 0xA0 at every counter.
    pub heartbeat_joint: DataIdList,
}

impl Default for DataIds {
    fn default() -> Self {
        Self {
            estop_button: [0x10; 16],
            estop_operator: [0x20; 16],
            estop_controller: [0x30; 16],
            estop_joint: [0x40; 16],
            emergency_controller: [0x50; 16],
            emergency_joint: [0x60; 16],
            valve_command: [0x70; 16],
            sensor: [0x80; 16],
            heartbeat_controller: [0x90; 16],
            heartbeat_joint: [0xA0; 16],
        }
    }
}

impl DataIds {
    /// The list field of `stream`.
    pub(super) fn get_mut(&mut self, stream: Stream) -> &mut DataIdList {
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
