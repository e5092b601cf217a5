//! The `[bus.data_ids]` section: the E2E data ID list of every stream.

use super::PerStream;

/// A data ID list: entry `c` is appended to the CRC input of a frame whose
/// alive counter is `c`.
pub type DataIdList = [u8; 16];

/// E2E Profile 2 data ID lists of the streams (`[bus.data_ids]`).
///
/// These are node id 1's; another joint's per-node streams use these lists
/// XOR (node id - 1) (`ProtocolConfig::for_node`).
///
/// Defaults: one data ID per stream at every counter, 0x10 (estop_button)
/// through 0xA0 (heartbeat_joint) in `PerStream`'s field order. A constant list keeps the
/// CRC's Hamming distance 4: a flipped counter bit then does not also change
/// the data ID, so every 1-, 2- and 3-bit error is detected. Lists that vary
/// with the counter are allowed if they still catch every 1- and 2-bit
/// error (checked by `validate`).
pub type DataIds = PerStream<DataIdList>;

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
