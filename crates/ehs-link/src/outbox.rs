//! The streams one end sends: an alive counter and a sent count each.

use ehs_protocol::{Message, ProtocolConfig, RawFrame, Stream, encode};

use crate::LinkError;

/// One transmitted stream: its alive counter and how many frames went out.
#[derive(Clone, Copy, Debug)]
struct TxStream {
    stream: Stream,
    id: u16,
    counter: u8,
    sent: u64,
}

/// The `M` streams one end sends.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Outbox<const M: usize> {
    tx: [TxStream; M],
}

impl<const M: usize> Outbox<M> {
    pub(crate) fn new(streams: [Stream; M], cfg: &ProtocolConfig) -> Self {
        Self {
            tx: streams.map(|stream| TxStream {
                stream,
                id: cfg.id(stream),
                counter: 0,
                sent: 0,
            }),
        }
    }

    /// Encodes `msg` with the next alive counter of its stream. The counter
    /// advances even if the frame is then not sent, so a receiver sees the
    /// gap.
    pub(crate) fn encode(
        &mut self,
        msg: &Message,
        cfg: &ProtocolConfig,
    ) -> Result<RawFrame, LinkError> {
        let stream = msg.stream();
        let tx =
            self.tx
                .iter_mut()
                .find(|t| t.stream == stream)
                .ok_or(LinkError::NotTransmitted {
                    stream: stream.name(),
                })?;
        let frame = encode(msg, tx.counter, cfg).map_err(|source| LinkError::Encode {
            stream: stream.name(),
            source,
        })?;
        tx.counter = (tx.counter + 1) & 0x0F;
        Ok(frame)
    }

    /// Counts a frame with CAN ID `id` the bus accepted (if it is one of
    /// these streams').
    pub(crate) fn note_sent(&mut self, id: u16) {
        if let Some(tx) = self.tx.iter_mut().find(|t| t.id == id) {
            tx.sent += 1;
        }
    }

    /// Frames of `stream` put on the bus; `None` if not one of these.
    pub(crate) fn sent(&self, stream: Stream) -> Option<u64> {
        self.tx.iter().find(|t| t.stream == stream).map(|t| t.sent)
    }
}
