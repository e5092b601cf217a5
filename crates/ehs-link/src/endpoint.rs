//! What both links share: the bus, the inbox, the transmit counters.

use ehs_can::{BusError, CanBus, Frame};
use ehs_protocol::{EStop, Message, ProtocolConfig, RawFrame, Reception, Stream, encode};

use crate::inbox::Inbox;
use crate::{LinkError, MAX_FRAMES_PER_POLL, Stamped};

/// One transmitted stream: its alive counter and how many frames went out.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TxStream {
    stream: Stream,
    id: u16,
    counter: u8,
    sent: u64,
}

/// What one drain of the bus found, besides the receptions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Drain {
    pub(crate) frames: usize,
    pub(crate) rejected: usize,
    pub(crate) bus_error: Option<BusError>,
    pub(crate) truncated: bool,
}

/// A bus endpoint receiving `N` streams and sending `M`.
#[derive(Debug)]
pub(crate) struct Endpoint<B, const N: usize, const M: usize> {
    pub(crate) bus: B,
    pub(crate) cfg: ProtocolConfig,
    pub(crate) inbox: Inbox<N>,
    tx: [TxStream; M],
}

impl<B: CanBus, const N: usize, const M: usize> Endpoint<B, N, M> {
    /// `cfg` must have passed `validate`.
    pub(crate) fn new(bus: B, cfg: &ProtocolConfig, rx: [Stream; N], tx: [Stream; M]) -> Self {
        Self {
            bus,
            cfg: *cfg,
            inbox: Inbox::new(rx, cfg),
            tx: tx.map(|stream| TxStream {
                stream,
                id: cfg.id(stream),
                counter: 0,
                sent: 0,
            }),
        }
    }

    /// Drains up to `MAX_FRAMES_PER_POLL` frames, calling `on` for each frame
    /// a receiver classified (usable or not).
    pub(crate) fn drain(&mut self, mut on: impl FnMut(Stream, &Reception)) -> Drain {
        let mut drain = Drain::default();
        for _ in 0..MAX_FRAMES_PER_POLL {
            match self.bus.try_recv() {
                Ok(Some(frame)) => {
                    drain.frames += 1;
                    match self.inbox.route(&frame) {
                        Some((stream, reception)) => {
                            if !reception.class.is_usable() {
                                drain.rejected += 1;
                            }
                            on(stream, &reception);
                        }
                        None => drain.rejected += 1,
                    }
                }
                Ok(None) => return drain,
                Err(error) => {
                    self.inbox.note_bus_error();
                    drain.bus_error = Some(error);
                    return drain;
                }
            }
        }
        self.inbox.note_truncated();
        drain.truncated = true;
        drain
    }

    /// Encodes `msg` with the next alive counter of its stream. The counter
    /// advances even if the frame is then not sent, so a receiver sees the
    /// gap.
    pub(crate) fn encode(&mut self, msg: &Message) -> Result<RawFrame, LinkError> {
        let stream = msg.stream();
        let tx =
            self.tx
                .iter_mut()
                .find(|t| t.stream == stream)
                .ok_or(LinkError::NotTransmitted {
                    stream: stream.name(),
                })?;
        let frame = encode(msg, tx.counter, &self.cfg).map_err(|source| LinkError::Encode {
            stream: stream.name(),
            source,
        })?;
        tx.counter = (tx.counter + 1) & 0x0F;
        Ok(frame)
    }

    /// Puts `raw` on the bus as it is (fault injection may have changed it).
    pub(crate) fn send_raw(&mut self, raw: &RawFrame) -> Result<(), LinkError> {
        self.bus.send(&Frame::from_array(raw.id, raw.data))?;
        if let Some(tx) = self.tx.iter_mut().find(|t| t.id == raw.id.as_raw()) {
            tx.sent += 1;
        }
        Ok(())
    }

    pub(crate) fn transmit(&mut self, msg: &Message) -> Result<(), LinkError> {
        let raw = self.encode(msg)?;
        self.send_raw(&raw)
    }

    /// Frames of `stream` this endpoint put on the bus; `None` if it does not
    /// send that stream.
    pub(crate) fn sent(&self, stream: Stream) -> Option<u64> {
        self.tx.iter().find(|t| t.stream == stream).map(|t| t.sent)
    }
}

/// Keeps the newest e-stop per source.
pub(crate) fn record_estop(slots: &mut [Option<Stamped<EStop>>; 3], e: Stamped<EStop>) {
    let source = e.value.source;
    let index = slots
        .iter()
        .position(|s| s.is_some_and(|s| s.value.source == source))
        .or_else(|| slots.iter().position(Option::is_none));
    if let Some(i) = index {
        slots[i] = Some(e);
    }
}

/// An engaged e-stop wins over a release; among equals the later one.
pub(crate) fn merge_estop(seen: Option<EStop>, next: EStop) -> Option<EStop> {
    match seen {
        Some(first) if first.engaged => Some(first),
        _ => Some(next),
    }
}
