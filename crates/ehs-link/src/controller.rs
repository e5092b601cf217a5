//! The controller daemon's end of the link.

use std::time::Duration;

use ehs_can::{BusError, BusState, CanBus, Id};
use ehs_protocol::{
    EStop, EStopCause, EStopSource, Emergency, FaultCode, Heartbeat, Invalid, Message, Node,
    NodeState, ProtocolConfig, RxCounters, SensorFrame, Stream, ValveCommand, ValveMode,
};

use crate::endpoint::{Endpoint, merge_estop, record_estop};
use crate::inbox::{LinkCounters, receive_ids};
use crate::{LinkError, Stamped};

/// Streams the controller receives.
const RX: [Stream; 6] = [
    Stream::Sensor,
    Stream::HeartbeatJoint,
    Stream::EmergencyJoint,
    Stream::EStopButton,
    Stream::EStopOperator,
    Stream::EStopJoint,
];
/// Streams the controller sends.
const TX: [Stream; 4] = [
    Stream::ValveCommand,
    Stream::HeartbeatController,
    Stream::EStopController,
    Stream::EmergencyController,
];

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

/// The controller's protocol endpoint: receives sensor frames, joint
/// heartbeats and emergencies, and e-stops; sends valve commands,
/// heartbeats, e-stops and emergencies, each with its own alive counter.
#[derive(Debug)]
pub struct ControllerLink<B> {
    endpoint: Endpoint<B, 6, 4>,
    sensor: Option<Stamped<SensorFrame>>,
    joint_heartbeat: Option<Stamped<Heartbeat>>,
    joint_emergency: Option<Stamped<Emergency>>,
    estops: [Option<Stamped<EStop>>; 3],
}

/// The CAN IDs a controller's socket must receive (its kernel filter list).
pub fn controller_receive_ids(cfg: &ProtocolConfig) -> Vec<Id> {
    receive_ids(&RX, cfg)
}

impl<B: CanBus> ControllerLink<B> {
    /// A link over `bus`; fails if `cfg` does not validate.
    pub fn new(bus: B, cfg: &ProtocolConfig) -> Result<Self, Invalid> {
        cfg.validate()?;
        Ok(Self {
            endpoint: Endpoint::new(bus, cfg, RX, TX),
            sensor: None,
            joint_heartbeat: None,
            joint_emergency: None,
            estops: [None; 3],
        })
    }

    /// Drains the pending frames without blocking and classifies each; `now`
    /// is the caller's monotonic time, recorded as their arrival time.
    pub fn poll(&mut self, now: Duration) -> ControllerPoll {
        let mut out = ControllerPoll::default();
        let Self {
            endpoint,
            sensor,
            joint_heartbeat,
            joint_emergency,
            estops,
        } = self;
        let drain = endpoint.drain(|_, reception| {
            let Some(message) = reception.message else {
                return;
            };
            let class = reception.class;
            match message {
                Message::Sensor(s) if class.is_usable() => {
                    *sensor = Some(Stamped::new(s, now, class));
                    out.sensor = Some(s);
                }
                Message::Heartbeat(h) if class.is_usable() => {
                    *joint_heartbeat = Some(Stamped::new(h, now, class));
                    out.joint_heartbeat = Some(h);
                }
                Message::Emergency(e) => {
                    *joint_emergency = Some(Stamped::new(e, now, class));
                    out.joint_emergency = Some(e);
                }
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

    /// The newest usable sensor frame ever received, with its arrival time.
    pub fn latest_sensor(&self) -> Option<Stamped<SensorFrame>> {
        self.sensor
    }

    /// The newest usable joint heartbeat.
    pub fn joint_heartbeat(&self) -> Option<Stamped<Heartbeat>> {
        self.joint_heartbeat
    }

    /// The newest joint emergency frame with a valid CRC.
    pub fn joint_emergency(&self) -> Option<Stamped<Emergency>> {
        self.joint_emergency
    }

    /// The newest e-stop frame (valid CRC) from `source`.
    pub fn estop(&self, source: EStopSource) -> Option<Stamped<EStop>> {
        self.estops
            .iter()
            .flatten()
            .find(|e| e.value.source == source)
            .copied()
    }

    /// Sends a valve command with the configured time-to-live.
    pub fn send_command(
        &mut self,
        current_a: f64,
        mode: ValveMode,
        supervisor: NodeState,
    ) -> Result<(), LinkError> {
        let ttl_ms = self.endpoint.cfg.command_ttl_ms();
        self.endpoint.transmit(&Message::ValveCommand(ValveCommand {
            mode,
            current_a,
            ttl_ms,
            supervisor,
        }))
    }

    /// Sends the controller heartbeat; the error counters come from this
    /// link's receivers, the error-passive flag from the bus state.
    pub fn send_heartbeat(&mut self, state: NodeState, fault: FaultCode) -> Result<(), LinkError> {
        let (bad_crc_count, lost_count, sequence_error_count) =
            self.endpoint.inbox.heartbeat_counts();
        let error_passive = self.endpoint.bus.state() == BusState::ErrorPassive;
        self.endpoint.transmit(&Message::Heartbeat(Heartbeat {
            node: Node::Controller,
            state,
            fault,
            bad_crc_count,
            lost_count,
            sequence_error_count,
            error_passive,
        }))
    }

    /// Sends one controller e-stop frame (repetition is the caller's job).
    pub fn send_estop(&mut self, cause: EStopCause, engaged: bool) -> Result<(), LinkError> {
        self.endpoint.transmit(&Message::EStop(EStop {
            source: EStopSource::Controller,
            cause,
            engaged,
        }))
    }

    /// Sends one controller emergency frame.
    pub fn send_emergency(&mut self, fault: FaultCode, data: [u8; 4]) -> Result<(), LinkError> {
        self.endpoint.transmit(&Message::Emergency(Emergency {
            node: Node::Controller,
            fault,
            data,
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
