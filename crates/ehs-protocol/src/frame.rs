//! The protocol's frame, and how frames cross the boundary to a bus.
//!
//! The decoder reads any [`embedded_can::Frame`], so a received bus frame
//! goes to it as it is; the encoder produces a [`RawFrame`], which is an
//! [`embedded_can::Frame`] too.

use embedded_can::{Id, StandardId};

use crate::EncodeError;
use crate::config::ProtocolConfig;
use crate::e2e;

/// Data length of every protocol frame.
pub const FRAME_LEN: usize = 8;

/// A protocol frame as the encoder seals it: a standard ID and the 8 data
/// bytes the E2E CRC covers.
///
/// The protocol layer has its own frame type, rather than a bus's, because
/// every protocol frame has this one shape (standard ID, data frame, exactly
/// 8 bytes), which the type then guarantees; because fault injection needs
/// the bytes writable, to corrupt a value and [`reseal`](Self::reseal) it;
/// and so that the codec depends on no bus. It implements
/// [`embedded_can::Frame`], so it is decoded like a received frame and
/// copied onto any bus whose frames implement that trait.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RawFrame {
    /// The stream's standard 11-bit identifier.
    pub id: StandardId,
    /// Byte 0 is the CRC, the low nibble of byte 1 the alive counter.
    pub data: [u8; FRAME_LEN],
}

impl RawFrame {
    /// Recomputes the E2E CRC (byte 0) from bytes 1..=7, using the data ID
    /// of the frame's stream and alive counter. For fault injection (a
    /// corrupted value with a valid CRC) and fuzzing; `encode` already
    /// produces sealed frames.
    pub fn reseal(&mut self, cfg: &ProtocolConfig) -> Result<(), EncodeError> {
        let id = self.id.as_raw();
        let stream = cfg
            .stream_of(u32::from(id))
            .ok_or(EncodeError::UnknownId(id))?;
        let counter = e2e::counter(&self.data);
        e2e::seal(&mut self.data, counter, cfg.data_ids(stream));
        Ok(())
    }
}

impl embedded_can::Frame for RawFrame {
    /// A protocol frame; `None` unless `id` is standard and `data` is 8 bytes.
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            Id::Standard(id) => Some(Self {
                id,
                data: data.try_into().ok()?,
            }),
            Id::Extended(_) => None,
        }
    }

    /// `None`: remote frames are not part of the protocol.
    fn new_remote(_id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        None
    }

    fn is_extended(&self) -> bool {
        false
    }

    fn is_remote_frame(&self) -> bool {
        false
    }

    fn id(&self) -> Id {
        Id::Standard(self.id)
    }

    fn dlc(&self) -> usize {
        FRAME_LEN
    }

    fn data(&self) -> &[u8] {
        &self.data
    }
}

#[cfg(test)]
mod tests {
    use embedded_can::{ExtendedId, Frame as _};

    use super::*;

    fn id(raw: u16) -> StandardId {
        StandardId::new(raw).unwrap()
    }

    #[test]
    fn only_standard_eight_byte_data_frames_are_protocol_frames() {
        let frame = RawFrame::new(id(0x101), &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        assert_eq!(frame.id(), Id::Standard(id(0x101)));
        assert!(frame.is_standard() && frame.is_data_frame());
        assert_eq!(
            (frame.dlc(), frame.data()),
            (8, &[1, 2, 3, 4, 5, 6, 7, 8][..])
        );
        assert_eq!(RawFrame::new(id(0x101), &[0; 7]), None);
        assert_eq!(RawFrame::new(id(0x101), &[0; 9]), None);
        assert_eq!(
            RawFrame::new(ExtendedId::new(0x101).unwrap(), &[0; 8]),
            None
        );
        assert_eq!(RawFrame::new_remote(id(0x101), 8), None);
    }

    #[test]
    fn reseal_rejects_unknown_id() {
        let mut f = RawFrame {
            id: id(0x555),
            data: [0; 8],
        };
        assert_eq!(
            f.reseal(&ProtocolConfig::new(2.0)),
            Err(EncodeError::UnknownId(0x555))
        );
    }
}
