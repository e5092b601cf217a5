//! The valve/joint node's end of the link.

use std::time::Duration;

use ehs_can::{BusError, BusState, CanBus, Id};
use ehs_protocol::{
    EStop, EStopCause, EStopSource, Emergency, FaultCode, Heartbeat, Invalid, Message, Node,
    NodeState, ProtocolConfig, RawFrame, RxCounters, SensorFrame, Stream, ValveCommand, ValveMode,
};

use crate::endpoint::{Endpoint, merge_estop, record_estop};
use crate::inbox::{LinkCounters, receive_ids};
use crate::{LinkError, Stamped};

/// Streams the joint node receives.
const RX: [Stream; 6] = [
    Stream::ValveCommand,
    Stream::HeartbeatController,
    Stream::EmergencyController,
    Stream::EStopButton,
    Stream::EStopOperator,
    Stream::EStopController,
];
/// Streams the joint node sends.
const TX: [Stream; 4] = [
    Stream::Sensor,
    Stream::HeartbeatJoint,
    Stream::EmergencyJoint,
    Stream::EStopJoint,
];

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

/// The joint node's protocol endpoint: receives valve commands, controller
/// heartbeats and emergencies, and e-stops; sends sensor frames,
/// heartbeats, emergencies and e-stops, each with its own alive counter.
#[derive(Debug)]
pub struct JointNodeLink<B> {
    endpoint: Endpoint<B, 6, 4>,
    command: Option<Stamped<ValveCommand>>,
    controller_heartbeat: Option<Stamped<Heartbeat>>,
    estops: [Option<Stamped<EStop>>; 3],
}

/// The CAN IDs a joint node's socket must receive (its kernel filter list).
pub fn joint_receive_ids(cfg: &ProtocolConfig) -> Vec<Id> {
    receive_ids(&RX, cfg)
}

impl<B: CanBus> JointNodeLink<B> {
    /// A link over `bus`; fails if `cfg` does not validate.
    pub fn new(bus: B, cfg: &ProtocolConfig) -> Result<Self, Invalid> {
        cfg.validate()?;
        Ok(Self {
            endpoint: Endpoint::new(bus, cfg, RX, TX),
            command: None,
            controller_heartbeat: None,
            estops: [None; 3],
        })
    }

    /// Drains the pending frames without blocking and classifies each; `now`
    /// is the caller's monotonic time, recorded as their arrival time.
    pub fn poll(&mut self, now: Duration) -> NodePoll {
        let mut out = NodePoll::default();
        let Self {
            endpoint,
            command,
            controller_heartbeat,
            estops,
        } = self;
        let drain = endpoint.drain(|_, reception| {
            let Some(message) = reception.message else {
                return;
            };
            let class = reception.class;
            match message {
                Message::ValveCommand(c) if class.is_usable() => {
                    *command = Some(Stamped::new(c, now, class));
                    out.command = Some(c);
                    out.fault_reset |= c.mode == ValveMode::FaultReset;
                }
                Message::Heartbeat(h) if class.is_usable() => {
                    *controller_heartbeat = Some(Stamped::new(h, now, class));
                    out.controller_heartbeat = Some(h);
                }
                Message::Emergency(e) => out.controller_emergency = Some(e),
                Message::EStop(e) => {
                    record_estop(estops, Stamped::new(e, now, class));
                    out.estop = merge_estop(out.estop, e);
                }
                _ => {}
            }
        });
        out.frames = drain.frames;
        out.rejected = drain.rejected;
        out.bus_error = drain.bus_error;
        out.truncated = drain.truncated;
        out
    }

    /// The newest usable valve command ever received, with its arrival time.
    pub fn latest_command(&self) -> Option<Stamped<ValveCommand>> {
        self.command
    }

    /// The newest usable controller heartbeat.
    pub fn controller_heartbeat(&self) -> Option<Stamped<Heartbeat>> {
        self.controller_heartbeat
    }

    /// The newest e-stop frame (valid CRC) from `source`.
    pub fn estop(&self, source: EStopSource) -> Option<Stamped<EStop>> {
        self.estops
            .iter()
            .flatten()
            .find(|e| e.value.source == source)
            .copied()
    }

    /// Encodes `msg` (one of the node's streams) with that stream's next
    /// alive counter, without sending it: for fault injection, followed by
    /// [`send_raw`](Self::send_raw).
    pub fn encode(&mut self, msg: &Message) -> Result<RawFrame, LinkError> {
        self.endpoint.encode(msg)
    }

    /// Puts a frame on the bus as it is.
    pub fn send_raw(&mut self, raw: &RawFrame) -> Result<(), LinkError> {
        self.endpoint.send_raw(raw)
    }

    /// Sends a sensor frame.
    pub fn send_sensor(&mut self, sensor: &SensorFrame) -> Result<(), LinkError> {
        self.endpoint.transmit(&Message::Sensor(*sensor))
    }

    /// Sends the joint heartbeat; the error counters come from this link's
    /// receivers, the error-passive flag from the bus state.
    pub fn send_heartbeat(&mut self, state: NodeState, fault: FaultCode) -> Result<(), LinkError> {
        let (bad_crc_count, lost_count, sequence_error_count) =
            self.endpoint.inbox.heartbeat_counts();
        let error_passive = self.endpoint.bus.state() == BusState::ErrorPassive;
        self.endpoint.transmit(&Message::Heartbeat(Heartbeat {
            node: Node::Joint,
            state,
            fault,
            bad_crc_count,
            lost_count,
            sequence_error_count,
            error_passive,
        }))
    }

    /// Sends one joint emergency frame.
    pub fn send_emergency(&mut self, fault: FaultCode, data: [u8; 4]) -> Result<(), LinkError> {
        self.endpoint.transmit(&Message::Emergency(Emergency {
            node: Node::Joint,
            fault,
            data,
        }))
    }

    /// Sends one joint e-stop frame (repetition is the caller's job).
    pub fn send_estop(&mut self, cause: EStopCause, engaged: bool) -> Result<(), LinkError> {
        self.endpoint.transmit(&Message::EStop(EStop {
            source: EStopSource::JointNode,
            cause,
            engaged,
        }))
    }

    /// Per-class counts of a received stream; `None` if not received here.
    pub fn counters(&self, stream: Stream) -> Option<RxCounters> {
        self.endpoint.inbox.counters(stream)
    }

    /// Per-class counts summed over every received stream.
    pub fn rx_totals(&self) -> RxCounters {
        self.endpoint.inbox.totals()
    }

    /// Frames no receiver took, and poll statistics.
    pub fn link_counters(&self) -> LinkCounters {
        self.endpoint.inbox.link_counters()
    }

    /// Frames of `stream` put on the bus; `None` if not sent here.
    pub fn sent(&self, stream: Stream) -> Option<u64> {
        self.endpoint.sent(stream)
    }

    /// The protocol configuration.
    pub fn config(&self) -> &ProtocolConfig {
        &self.endpoint.cfg
    }

    /// The bus.
    pub fn bus(&self) -> &B {
        &self.endpoint.bus
    }

    /// The bus, mutably (e.g. to update a recording adapter's clock).
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.endpoint.bus
    }
}
