//! Frame encoding and decoding: [`encode`] and [`decode`] dispatch to one
//! module per message family, each of which owns its byte layout; the E2E
//! counter and CRC are sealed and checked by `crate::e2e`.

mod emergency;
mod error;
mod estop;
mod heartbeat;
mod sensor;
mod signal;
mod valve_command;

#[cfg(test)]
mod tests;

use embedded_can::{Frame, Id, StandardId};

use crate::config::ProtocolConfig;
use crate::e2e;
use crate::frame::{FRAME_LEN, RawFrame};
use crate::message::{Message, Node};
use crate::stream::Stream;

pub(crate) use error::PayloadError;
pub use error::{DecodeError, EncodeError};

/// Encodes `msg` with alive counter `counter` (0..=15) into a sealed frame
/// on the message's stream.
///
/// Physical values are rounded to the nearest count and must then lie in
/// the signal's valid range; nothing is clamped. NaN/∞ are errors (use
/// `None` for an invalid angle or unavailable pressure).
pub fn encode(msg: &Message, counter: u8, cfg: &ProtocolConfig) -> Result<RawFrame, EncodeError> {
    if counter > 0x0F {
        return Err(EncodeError::CounterOutOfRange(counter));
    }
    let mut d = [0u8; FRAME_LEN];
    let high_nibble = match msg {
        Message::ValveCommand(c) => valve_command::encode(c, cfg, &mut d)?,
        Message::Sensor(s) => sensor::encode(s, &mut d)?,
        Message::EStop(e) => estop::encode(e, &mut d),
        Message::Heartbeat(h) => heartbeat::encode(h, &mut d),
        Message::Emergency(e) => emergency::encode(e, &mut d),
    };
    d[1] = high_nibble << 4;
    let stream = msg.stream();
    e2e::seal(&mut d, counter, cfg.data_ids(stream));
    let id = cfg.id(stream);
    let id = StandardId::new(id).ok_or(EncodeError::NotStandardId(id))?;
    Ok(RawFrame { id, data: d })
}

/// Decodes and verifies a received frame (any [`embedded_can::Frame`], e.g.
/// the bus's own); returns the message and its alive counter. Sequence
/// checking is the job of [`crate::Receiver`].
pub fn decode<F: Frame>(frame: &F, cfg: &ProtocolConfig) -> Result<(Message, u8), DecodeError> {
    let id = match frame.id() {
        Id::Extended(id) => return Err(DecodeError::Extended { id: id.as_raw() }),
        Id::Standard(id) => u32::from(id.as_raw()),
    };
    if frame.is_remote_frame() {
        return Err(DecodeError::Remote { id });
    }
    let stream = cfg.stream_of(id).ok_or(DecodeError::UnknownId { id })?;
    decode_payload(stream, frame.data(), cfg).map_err(|e| e.at(id))
}

/// Length, CRC and content checks of a frame already known to belong to
/// `stream`.
pub(crate) fn decode_payload(
    stream: Stream,
    data: &[u8],
    cfg: &ProtocolConfig,
) -> Result<(Message, u8), PayloadError> {
    let d: &[u8; FRAME_LEN] = data
        .try_into()
        .map_err(|_| PayloadError::BadLength(data.len()))?;
    if !e2e::is_intact(d, cfg.data_ids(stream)) {
        return Err(PayloadError::BadCrc);
    }
    let high_nibble = d[1] >> 4;
    let msg = match stream {
        Stream::ValveCommand => Message::ValveCommand(valve_command::decode(d, high_nibble, cfg)?),
        Stream::Sensor => Message::Sensor(sensor::decode(d, high_nibble)),
        Stream::EStopButton
        | Stream::EStopOperator
        | Stream::EStopController
        | Stream::EStopJoint => Message::EStop(estop::decode(d, high_nibble, stream)?),
        Stream::HeartbeatController => {
            Message::Heartbeat(heartbeat::decode(d, high_nibble, Node::Controller)?)
        }
        Stream::HeartbeatJoint => {
            Message::Heartbeat(heartbeat::decode(d, high_nibble, Node::Joint)?)
        }
        Stream::EmergencyController => {
            Message::Emergency(emergency::decode(d, high_nibble, Node::Controller)?)
        }
        Stream::EmergencyJoint => {
            Message::Emergency(emergency::decode(d, high_nibble, Node::Joint)?)
        }
    };
    Ok((msg, e2e::counter(d)))
}
