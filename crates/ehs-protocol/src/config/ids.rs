//! The `[bus.ids]` section: the CAN ID of every stream.

use super::PerStream;

/// Largest standard (11-bit) CAN identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// Standard CAN IDs of the streams (`[bus.ids]`). Lower ID = higher priority.
///
/// These are node id 1's; another joint's per-node streams are offset from
/// them (`ProtocolConfig::for_node`). Defaults: e-stops 0x010 (button), 0x011
/// (operator), 0x012 (controller), 0x013 (joint); emergencies 0x081
/// (controller), 0x082 (joint); valve command 0x100, sensor 0x101; heartbeats
/// 0x701 (controller), 0x702 (joint).
pub type MessageIds = PerStream<u16>;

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
