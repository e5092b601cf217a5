//! What the node tells about itself besides its frames: the true plant at a sensor tick
//! (for traces and tracking metrics) and the counts of what it did.

use std::time::Duration;

use ehs_link::LinkError;
use ehs_model::PlantState;
use ehs_protocol::NodeState;

/// What the node did since it started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// Steps run, those the loop missed and [coasted](JointNode::coast) over included.
    pub steps: u64,
    /// Steps the loop missed (it woke late) and coasted over.
    pub missed_steps: u64,
    /// Sensor ticks whose frame went out merged into a later tick's (missed steps).
    pub merged_sensor_frames: u64,
    /// Heartbeat ticks whose frame went out merged into a later tick's (missed steps).
    pub merged_heartbeats: u64,
    /// Usable valve commands received.
    pub commands: u64,
    /// Deadman trips (each latched until a fault reset).
    pub deadman_trips: u64,
    /// Controller heartbeats lost (each latched until a fault reset).
    pub heartbeat_losses: u64,
    /// E-stops latched.
    pub estops: u64,
    /// Fault resets that cleared something.
    pub fault_resets: u64,
    /// Frames the node tried to send but the bus refused.
    pub tx_errors: u64,
    /// Frames that could not be encoded.
    pub encode_errors: u64,
    /// The first transmit or encode error.
    pub first_tx_error: Option<LinkError>,
}

/// The true plant at a sensor tick, for traces and tracking metrics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth {
    /// Node time of the tick.
    pub t: Duration,
    /// The plant state (not delayed).
    pub state: PlantState,
    /// Coil current applied now, A.
    pub current_a: f64,
    /// Largest |coil current| applied since the previous tick, A.
    pub peak_current_a: f64,
    /// The node's state.
    pub node_state: NodeState,
    /// How late this step ran (its `now` after its nominal time).
    pub late: Duration,
}
