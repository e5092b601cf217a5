//! One value per stream, as the `[bus.ids]` and `[bus.data_ids]` sections hold them.

use serde::{Deserialize, Serialize};

use crate::stream::Stream;

/// A value for each of the protocol's streams, named by the stream's TOML key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(
    default,
    deny_unknown_fields,
    bound(deserialize = "T: Deserialize<'de>, PerStream<T>: Default")
)]
pub struct PerStream<T> {
    /// The e-stop button's stream.
    pub estop_button: T,
    /// The operator's e-stop (`ehsctl`).
    pub estop_operator: T,
    /// The controller's e-stop.
    pub estop_controller: T,
    /// The joint node's e-stop.
    pub estop_joint: T,
    /// The controller's fault events.
    pub emergency_controller: T,
    /// The joint node's fault events.
    pub emergency_joint: T,
    /// Valve commands, controller to joint node.
    pub valve_command: T,
    /// Sensor frames, joint node to controller.
    pub sensor: T,
    /// The controller's heartbeat.
    pub heartbeat_controller: T,
    /// The joint node's heartbeat.
    pub heartbeat_joint: T,
}

impl<T> PerStream<T> {
    /// The value of `stream`.
    pub fn get(&self, stream: Stream) -> &T {
        match stream {
            Stream::EStopButton => &self.estop_button,
            Stream::EStopOperator => &self.estop_operator,
            Stream::EStopController => &self.estop_controller,
            Stream::EStopJoint => &self.estop_joint,
            Stream::EmergencyController => &self.emergency_controller,
            Stream::EmergencyJoint => &self.emergency_joint,
            Stream::ValveCommand => &self.valve_command,
            Stream::Sensor => &self.sensor,
            Stream::HeartbeatController => &self.heartbeat_controller,
            Stream::HeartbeatJoint => &self.heartbeat_joint,
        }
    }

    /// The value of `stream`, mutably.
    pub fn get_mut(&mut self, stream: Stream) -> &mut T {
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
