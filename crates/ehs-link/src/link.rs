//! [`Link`]: one end of the protocol over a bus, and everything both ends do
//! alike. What differs (which peer data is kept, what a poll reports, the
//! cyclic message sent) is in `controller.rs` and `node.rs`.

use std::time::Duration;

use ehs_can::{BusError, BusState, CanBus, Frame};
use ehs_protocol::{
    Classification, EStop, EStopCause, EStopSource, Emergency, FaultCode, Heartbeat, Invalid,
    Message, NodeState, ProtocolConfig, RawFrame, RxCounters, Stream,
};

use crate::estops::{self, EStops};
use crate::outbox::Outbox;
use crate::receivers::{LinkCounters, StreamReceivers};
use crate::role::{RX_STREAMS, Role, TX_STREAMS};
use crate::{LinkError, MAX_FRAMES_PER_POLL, Stamped};

/// One end of the link over the bus `B`, with role `R`: one receiver per
/// stream it receives, one alive counter per stream it sends. Use it as
/// [`ControllerLink`](crate::ControllerLink) or
/// [`JointNodeLink`](crate::JointNodeLink).
#[derive(Debug)]
pub struct Link<B, R> {
    bus: B,
    cfg: ProtocolConfig,
    receivers: StreamReceivers<RX_STREAMS>,
    outbox: Outbox<TX_STREAMS>,
    estops: EStops,
    /// The role's newest peer data.
    pub(crate) end: R,
}

/// What one drain of the bus found, besides the messages.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Drain {
    pub(crate) frames: usize,
    pub(crate) rejected: usize,
    pub(crate) estop: Option<EStop>,
    pub(crate) bus_error: Option<BusError>,
    pub(crate) truncated: bool,
}

impl<B: CanBus, R: Role> Link<B, R> {
    /// A link over `bus`; fails if `cfg` does not validate.
    pub fn new(bus: B, cfg: &ProtocolConfig) -> Result<Self, Invalid> {
        cfg.validate()?;
        Ok(Self {
            bus,
            cfg: *cfg,
            receivers: StreamReceivers::new(R::RX, cfg),
            outbox: Outbox::new(R::TX, cfg),
            estops: EStops::default(),
            end: R::default(),
        })
    }

    /// Drains up to `MAX_FRAMES_PER_POLL` frames without blocking. E-stops
    /// (valid CRC, any sequence state) are kept here; every other decoded
    /// message goes to `on` with its classification, usable or not.
    pub(crate) fn drain(
        &mut self,
        now: Duration,
        mut on: impl FnMut(&mut R, Message, Classification),
    ) -> Drain {
        let mut drain = Drain::default();
        for _ in 0..MAX_FRAMES_PER_POLL {
            let frame = match self.bus.try_recv() {
                Ok(Some(frame)) => frame,
                Ok(None) => return drain,
                Err(error) => {
                    self.receivers.note_bus_error();
                    drain.bus_error = Some(error);
                    return drain;
                }
            };
            drain.frames += 1;
            let Some(reception) = self.receivers.route(&frame) else {
                drain.rejected += 1;
                continue;
            };
            let class = reception.class;
            if !class.is_usable() {
                drain.rejected += 1;
            }
            match reception.message {
                Some(Message::EStop(e)) => {
                    self.estops.record(Stamped::new(e, now, class));
                    drain.estop = estops::merge(drain.estop, e);
                }
                Some(message) => on(&mut self.end, message, class),
                None => {}
            }
        }
        self.receivers.note_truncated();
        drain.truncated = true;
        drain
    }

    /// The newest e-stop frame (valid CRC) from `source`.
    pub fn estop(&self, source: EStopSource) -> Option<Stamped<EStop>> {
        self.estops.newest(source)
    }

    /// Encodes `msg` (one of this end's streams) with that stream's next
    /// alive counter, without sending it: for fault injection, followed by
    /// [`send_raw`](Self::send_raw).
    pub fn encode(&mut self, msg: &Message) -> Result<RawFrame, LinkError> {
        self.outbox.encode(msg, &self.cfg)
    }

    /// Puts a frame on the bus as it is (fault injection may have changed it).
    pub fn send_raw(&mut self, raw: &RawFrame) -> Result<(), LinkError> {
        self.bus.send(&Frame::from_array(raw.id, raw.data))?;
        self.outbox.note_sent(raw.id.as_raw());
        Ok(())
    }

    /// Encodes and sends `msg`.
    pub(crate) fn transmit(&mut self, msg: &Message) -> Result<(), LinkError> {
        let raw = self.encode(msg)?;
        self.send_raw(&raw)
    }

    /// Sends this end's heartbeat; the error counters come from this link's
    /// receivers, the error-passive flag from the bus state.
    pub fn send_heartbeat(&mut self, state: NodeState, fault: FaultCode) -> Result<(), LinkError> {
        let (bad_crc_count, lost_count, sequence_error_count) = self.receivers.heartbeat_counts();
        let error_passive = self.bus.state() == BusState::ErrorPassive;
        self.transmit(&Message::Heartbeat(Heartbeat {
            node: R::NODE,
            state,
            fault,
            bad_crc_count,
            lost_count,
            sequence_error_count,
            error_passive,
        }))
    }

    /// Sends one e-stop frame of this end's source (repetition is the
    /// caller's job).
    pub fn send_estop(&mut self, cause: EStopCause, engaged: bool) -> Result<(), LinkError> {
        self.transmit(&Message::EStop(EStop {
            source: R::ESTOP_SOURCE,
            cause,
            engaged,
        }))
    }

    /// Sends one emergency frame of this end's node.
    pub fn send_emergency(&mut self, fault: FaultCode, data: [u8; 4]) -> Result<(), LinkError> {
        self.transmit(&Message::Emergency(Emergency {
            node: R::NODE,
            fault,
            data,
        }))
    }

    /// Per-class counts of a received stream; `None` if not received here.
    pub fn counters(&self, stream: Stream) -> Option<RxCounters> {
        self.receivers.counters(stream)
    }

    /// Per-class counts summed over every received stream.
    pub fn rx_totals(&self) -> RxCounters {
        self.receivers.totals()
    }

    /// Frames no receiver took, and poll statistics.
    pub fn link_counters(&self) -> LinkCounters {
        self.receivers.link_counters()
    }

    /// Frames of `stream` put on the bus; `None` if not sent here.
    pub fn sent(&self, stream: Stream) -> Option<u64> {
        self.outbox.sent(stream)
    }

    /// The protocol configuration.
    pub fn config(&self) -> &ProtocolConfig {
        &self.cfg
    }

    /// The bus.
    pub fn bus(&self) -> &B {
        &self.bus
    }

    /// The bus, mutably (e.g. to update a recording adapter's clock).
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }
}
