//! The controller daemon's end of the link.

use std::time::Duration;

use ehs_can::{BusError, CanBus, Id};
use ehs_protocol::{
    EStop, EStopSource, Emergency, Heartbeat, Message, Node, NodeState, ProtocolConfig,
    SensorFrame, Stream, ValveCommand, ValveMode,
};

use crate::link::Link;
use crate::receivers::receive_ids;
use crate::role::{RX_STREAMS, Role, TX_STREAMS};
use crate::{LinkError, Stamped};

/// The controller's end: receives sensor frames, joint heartbeats and
/// emergencies, and e-stops; sends valve commands, heartbeats, e-stops and
/// emergencies. As a value, the joint's newest data.
#[derive(Clone, Copy, Debug, Default)]
pub struct ControllerEnd {
    sensor: Option<Stamped<SensorFrame>>,
    joint_heartbeat: Option<Stamped<Heartbeat>>,
    joint_emergency: Option<Stamped<Emergency>>,
}

impl Role for ControllerEnd {
    const NODE: Node = Node::Controller;
    const ESTOP_SOURCE: EStopSource = EStopSource::Controller;
    const RX: [Stream; RX_STREAMS] = [
        Stream::Sensor,
        Stream::HeartbeatJoint,
        Stream::EmergencyJoint,
        Stream::EStopButton,
        Stream::EStopOperator,
        Stream::EStopJoint,
    ];
    const TX: [Stream; TX_STREAMS] = [
        Stream::ValveCommand,
        Stream::HeartbeatController,
        Stream::EStopController,
        Stream::EmergencyController,
    ];
}

/// The controller's protocol endpoint, each sent stream with its own alive
/// counter.
pub type ControllerLink<B> = Link<B, ControllerEnd>;

/// What one [`ControllerLink::poll`] found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControllerPoll {
    /// Frames drained.
    pub frames: usize,
    /// Drained frames that were not usable (rejected, stale, foreign, ...).
    pub rejected: usize,
    /// The newest usable sensor frame of this poll.
    pub sensor: Option<SensorFrame>,
    /// An e-stop frame with a valid CRC in any sequence state: the first
    /// engaged one of this poll, else the last release.
    pub estop: Option<EStop>,
    /// The newest usable joint heartbeat of this poll.
    pub joint_heartbeat: Option<Heartbeat>,
    /// The last joint emergency frame with a valid CRC of this poll.
    pub joint_emergency: Option<Emergency>,
    /// The bus error that ended the drain, if any.
    pub bus_error: Option<BusError>,
    /// The poll stopped at `MAX_FRAMES_PER_POLL`; more frames may be pending.
    pub truncated: bool,
}

/// The CAN IDs a controller's socket must receive (its kernel filter list).
pub fn controller_receive_ids(cfg: &ProtocolConfig) -> Vec<Id> {
    receive_ids(&ControllerEnd::RX, cfg)
}

impl<B: CanBus> ControllerLink<B> {
    /// Drains the pending frames without blocking and classifies each; `now`
    /// is the caller's monotonic time, recorded as their arrival time.
    pub fn poll(&mut self, now: Duration) -> ControllerPoll {
        let mut out = ControllerPoll::default();
        let drain = self.drain(now, |end, message, class| match message {
            Message::Sensor(s) if class.is_usable() => {
                end.sensor = Some(Stamped::new(s, now, class));
                out.sensor = Some(s);
            }
            Message::Heartbeat(h) if class.is_usable() => {
                end.joint_heartbeat = Some(Stamped::new(h, now, class));
                out.joint_heartbeat = Some(h);
            }
            Message::Emergency(e) => {
                end.joint_emergency = Some(Stamped::new(e, now, class));
                out.joint_emergency = Some(e);
            }
            _ => {}
        });
        ControllerPoll {
            frames: drain.frames,
            rejected: drain.rejected,
            estop: drain.estop,
            bus_error: drain.bus_error,
            truncated: drain.truncated,
            ..out
        }
    }

    /// The newest usable sensor frame ever received, with its arrival time.
    pub fn latest_sensor(&self) -> Option<Stamped<SensorFrame>> {
        self.end.sensor
    }

    /// The newest usable joint heartbeat.
    pub fn joint_heartbeat(&self) -> Option<Stamped<Heartbeat>> {
        self.end.joint_heartbeat
    }

    /// The newest joint emergency frame with a valid CRC.
    pub fn joint_emergency(&self) -> Option<Stamped<Emergency>> {
        self.end.joint_emergency
    }

    /// Sends a valve command with the configured time-to-live.
    pub fn send_command(
        &mut self,
        current_a: f64,
        mode: ValveMode,
        supervisor: NodeState,
    ) -> Result<(), LinkError> {
        let ttl_ms = self.config().command_ttl_ms();
        self.transmit(&Message::ValveCommand(ValveCommand {
            mode,
            current_a,
            ttl_ms,
            supervisor,
        }))
    }
}
