//! The `[bus.timing]` section: periods and timeouts.

use serde::{Deserialize, Serialize};

/// Periods and timeouts (`[bus.timing]`), all in microseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Timing {
    /// Sensor frame period. Default 1000 (1 kHz).
    pub sensor_period_us: u32,
    /// The controller faults when no usable sensor frame arrived for this
    /// long. Default 3000.
    pub sensor_timeout_us: u32,
    /// Valve command period. Default 1000 (1 kHz).
    pub command_period_us: u32,
    /// The joint node goes fail-safe and latches its deadman when no usable
    /// command arrived for this long; also the TTL the controller sends.
    /// Whole milliseconds, 1..=255 ms. Default 3000.
    pub valve_deadman_us: u32,
    /// Heartbeat period of every node. Default 20000.
    pub heartbeat_period_us: u32,
    /// A peer whose heartbeat is missing this long is lost. Default 100000.
    pub heartbeat_timeout_us: u32,
    /// Extra copies of an e-stop frame sent after the first. Default 2.
    pub estop_repeats: u8,
    /// Spacing of those copies. Default 1000.
    pub estop_repeat_interval_us: u32,
    /// Period of e-stop frames while engaged. Default 20000.
    pub estop_period_us: u32,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            sensor_period_us: 1_000,
            sensor_timeout_us: 3_000,
            command_period_us: 1_000,
            valve_deadman_us: 3_000,
            heartbeat_period_us: 20_000,
            heartbeat_timeout_us: 100_000,
            estop_repeats: 2,
            estop_repeat_interval_us: 1_000,
            estop_period_us: 20_000,
        }
    }
}
