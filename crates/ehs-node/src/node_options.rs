//! What a [`JointNode`](crate::node::JointNode) is built from besides the plant and the
//! bus, and why a build may be refused.

use std::time::Duration;

use ehs_protocol::ProtocolConfig;

use crate::faults::{FaultConfig, InvalidFault};
use crate::node::STEP;
use crate::valve_fault::ValveFaults;

/// Settings of the node besides the plant and the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeOptions {
    /// No usable command for this long (or the last command's TTL expired,
    /// whichever is first) latches the deadman.
    pub deadman: Duration,
    /// Joint angle at start, rad; the plant starts at rest there, holding
    /// gravity.
    pub initial_angle_rad: f64,
    /// Faults to inject into the node's transmissions.
    pub faults: FaultConfig,
    /// Faults of the valve itself (reversed, stuck), acting on the plant.
    pub valve_faults: ValveFaults,
    /// How often the node polls, checks the deadman and advances the plant:
    /// [`STEP`] (default) up to [`MAX_STEP`](crate::node::MAX_STEP), dividing the
    /// sensor period.
    /// Longer steps cost fewer wake-ups but delay commands by up to a step.
    pub step: Duration,
}

impl NodeOptions {
    /// The protocol's deadman (`valve_deadman_us`), 100 us steps, no faults.
    pub fn new(cfg: &ProtocolConfig, initial_angle_rad: f64) -> Self {
        Self {
            deadman: Duration::from_micros(u64::from(cfg.timing.valve_deadman_us)),
            initial_angle_rad,
            faults: FaultConfig::default(),
            valve_faults: ValveFaults::default(),
            step: STEP,
        }
    }
}

/// Why a node could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NodeError {
    /// A `[plant]` parameter is invalid.
    #[error("[plant] {key}: {reason}")]
    Plant {
        /// The key.
        key: &'static str,
        /// Why.
        reason: String,
    },
    /// A fault option is invalid.
    #[error(transparent)]
    Fault(#[from] InvalidFault),
    /// A node setting is invalid.
    #[error("{0}")]
    Setting(String),
}

/// `period` in whole steps; an error naming `key` unless it is a positive
/// multiple of `step`.
pub(crate) fn whole_steps(period: Duration, step: Duration, key: &str) -> Result<u64, NodeError> {
    let n = period.as_nanos() / step.as_nanos();
    if n == 0 || period.as_nanos() % step.as_nanos() != 0 {
        return Err(NodeError::Setting(format!(
            "{key}: must be a multiple of the node step ({} us), got {} us",
            step.as_micros(),
            period.as_micros()
        )));
    }
    Ok(n as u64)
}
