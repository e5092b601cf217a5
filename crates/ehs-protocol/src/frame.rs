//! The protocol's frames: what the encoder produces and the decoder reads.

use crate::EncodeError;
use crate::config::ProtocolConfig;
use crate::e2e;

/// Data length of every protocol frame.
pub const FRAME_LEN: usize = 8;

/// An encoded classic CAN data frame with a standard ID.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RawFrame {
    /// Standard 11-bit identifier.
    pub id: u16,
    /// Data length code; the encoder always sets 8. Values above 8 mean 8,
    /// as in classic CAN.
    pub len: u8,
    /// Payload (bytes beyond `len` are ignored).
    pub data: [u8; 8],
}

impl RawFrame {
    /// The payload bytes, `len` of them (at most 8).
    pub fn payload(&self) -> &[u8] {
        let len = usize::from(self.len).min(FRAME_LEN);
        &self.data[..len]
    }

    /// This frame as a decoder input (standard ID, data frame).
    pub fn view(&self) -> FrameView<'_> {
        FrameView {
            id: u32::from(self.id),
            extended: false,
            remote: false,
            data: self.payload(),
        }
    }

    /// Recomputes the E2E CRC (byte 0) from bytes 1..=7, using the data ID
    /// of the frame's stream and alive counter. For fault injection (a
    /// corrupted value with a valid CRC) and fuzzing; `encode` already
    /// produces sealed frames.
    pub fn reseal(&mut self, cfg: &ProtocolConfig) -> Result<(), EncodeError> {
        let stream = cfg
            .stream_of(u32::from(self.id))
            .ok_or(EncodeError::UnknownId(self.id))?;
        let counter = e2e::counter(&self.data);
        e2e::seal(&mut self.data, counter, cfg.data_ids(stream));
        Ok(())
    }
}

/// A received frame as the decoder sees it (build it from a socket frame).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameView<'a> {
    /// CAN identifier (11 or 29 bits).
    pub id: u32,
    /// The frame has a 29-bit identifier.
    pub extended: bool,
    /// The frame is a remote transmission request.
    pub remote: bool,
    /// Payload bytes.
    pub data: &'a [u8],
}
