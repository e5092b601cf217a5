//! The valve/joint node's end of the link.

use std::time::Duration;

use ehs_can::{BusError, CanBus, Id};
use ehs_protocol::{
    EStop, EStopSource, Emergency, Heartbeat, Message, Node, ProtocolConfig, SensorFrame, Stream,
    ValveCommand, ValveMode,
};

use crate::link::Link;
use crate::receivers::receive_ids;
use crate::role::{RX_STREAMS, Role, TX_STREAMS};
use crate::{LinkError, Stamped};

/// The joint node's end: receives valve commands, controller heartbeats and
/// emergencies, and e-stops; sends sensor frames, heartbeats, emergencies
/// and e-stops. As a value, the controller's newest data.
#[derive(Clone, Copy, Debug, Default)]
pub struct JointNodeEnd {
    command: Option<Stamped<ValveCommand>>,
    controller_heartbeat: Option<Stamped<Heartbeat>>,
}

impl Role for JointNodeEnd {
    const NODE: Node = Node::Joint;
    const ESTOP_SOURCE: EStopSource = EStopSource::JointNode;
    const RX: [Stream; RX_STREAMS] = [
        Stream::ValveCommand,
        Stream::HeartbeatController,
        Stream::EmergencyController,
        Stream::EStopButton,
        Stream::EStopOperator,
        Stream::EStopController,
    ];
    const TX: [Stream; TX_STREAMS] = [
        Stream::Sensor,
        Stream::HeartbeatJoint,
        Stream::EmergencyJoint,
        Stream::EStopJoint,
    ];
}

/// The joint node's protocol endpoint, each sent stream with its own alive
/// counter.
pub type JointNodeLink<B> = Link<B, JointNodeEnd>;

/// What one [`JointNodeLink::poll`] found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NodePoll {
    /// Frames drained.
    pub frames: usize,
    /// Drained frames that were not usable (rejected, stale, foreign, ...).
    pub rejected: usize,
    /// The newest usable valve command of this poll.
    pub command: Option<ValveCommand>,
    /// A usable `FaultReset` command was among this poll's frames (even if
    /// a newer command followed it), so that no reset is lost.
    pub fault_reset: bool,
    /// An e-stop frame with a valid CRC in any sequence state: the first
    /// engaged one of this poll, else the last release.
    pub estop: Option<EStop>,
    /// The newest usable controller heartbeat of this poll.
    pub controller_heartbeat: Option<Heartbeat>,
    /// The last controller emergency frame with a valid CRC of this poll.
    pub controller_emergency: Option<Emergency>,
    /// The bus error that ended the drain, if any.
    pub bus_error: Option<BusError>,
    /// The poll stopped at `MAX_FRAMES_PER_POLL`; more frames may be pending.
    pub truncated: bool,
}

/// The CAN IDs a joint node's socket must receive (its kernel filter list).
pub fn joint_receive_ids(cfg: &ProtocolConfig) -> Vec<Id> {
    receive_ids(&JointNodeEnd::RX, cfg)
}

impl<B: CanBus> JointNodeLink<B> {
    /// Drains the pending frames without blocking and classifies each; `now`
    /// is the caller's monotonic time, recorded as their arrival time.
    pub fn poll(&mut self, now: Duration) -> NodePoll {
        let mut out = NodePoll::default();
        let drain = self.drain(now, |end, message, class| match message {
            Message::ValveCommand(c) if class.is_usable() => {
                end.command = Some(Stamped::new(c, now, class));
                out.command = Some(c);
                out.fault_reset |= c.mode == ValveMode::FaultReset;
            }
            Message::Heartbeat(h) if class.is_usable() => {
                end.controller_heartbeat = Some(Stamped::new(h, now, class));
                out.controller_heartbeat = Some(h);
            }
            Message::Emergency(e) => out.controller_emergency = Some(e),
            _ => {}
        });
        NodePoll {
            frames: drain.frames,
            rejected: drain.rejected,
            estop: drain.estop,
            bus_error: drain.bus_error,
            truncated: drain.truncated,
            ..out
        }
    }

    /// The newest usable valve command ever received, with its arrival time.
    pub fn latest_command(&self) -> Option<Stamped<ValveCommand>> {
        self.end.command
    }

    /// The newest usable controller heartbeat.
    pub fn controller_heartbeat(&self) -> Option<Stamped<Heartbeat>> {
        self.end.controller_heartbeat
    }

    /// Sends a sensor frame.
    pub fn send_sensor(&mut self, sensor: &SensorFrame) -> Result<(), LinkError> {
        self.transmit(&Message::Sensor(*sensor))
    }
}
