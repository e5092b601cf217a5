//! Why a message could not be encoded or a frame was rejected.

/// Why a message could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// Alive counters are 4 bits.
    #[error("alive counter {0} is out of range 0..=15")]
    CounterOutOfRange(u8),
    /// NaN or infinite physical value.
    #[error("{signal} is not finite")]
    NotFinite {
        /// DBC signal name.
        signal: &'static str,
    },
    /// Physical value outside the signal's valid range.
    #[error("{signal} is outside its valid range")]
    OutOfRange {
        /// DBC signal name.
        signal: &'static str,
    },
    /// Value not allowed in combination with the rest of the frame.
    #[error("{signal}: {reason}")]
    InvalidValue {
        /// DBC signal name.
        signal: &'static str,
        /// One-line reason.
        reason: &'static str,
    },
    /// The stream's configured CAN ID is above 0x7FF (a configuration that
    /// did not pass `validate`).
    #[error("CAN ID 0x{0:X} is not a standard 11-bit ID")]
    NotStandardId(u16),
    /// `RawFrame::reseal` on an ID that no stream uses.
    #[error("no stream is configured with CAN ID 0x{0:03X}")]
    UnknownId(u16),
}

/// Why a frame was rejected. Checked in this order: frame kind, ID, length,
/// CRC, content.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// 29-bit identifiers are not part of the protocol.
    #[error("extended (29-bit) frame 0x{id:08X} is not part of the protocol")]
    Extended {
        /// CAN identifier.
        id: u32,
    },
    /// Remote frames are not part of the protocol.
    #[error("remote frame 0x{id:03X} is not part of the protocol")]
    Remote {
        /// CAN identifier.
        id: u32,
    },
    /// No stream is configured with this ID.
    #[error("CAN ID 0x{id:03X} is not part of the protocol")]
    UnknownId {
        /// CAN identifier.
        id: u32,
    },
    /// Every frame carries exactly 8 data bytes.
    #[error("frame 0x{id:03X} has {len} data bytes, expected 8")]
    BadLength {
        /// CAN identifier.
        id: u32,
        /// Received data length.
        len: usize,
    },
    /// E2E CRC mismatch (corruption, or a frame of another stream).
    #[error("frame 0x{id:03X} fails its E2E CRC")]
    BadCrc {
        /// CAN identifier.
        id: u32,
    },
    /// Valve command set point and its inverse disagree.
    #[error("frame 0x{id:03X}: set point and its inverse disagree")]
    InverseMismatch {
        /// CAN identifier.
        id: u32,
    },
    /// A reserved or inconsistent value behind a valid CRC.
    #[error("frame 0x{id:03X}: {signal}: {reason}")]
    InvalidValue {
        /// CAN identifier.
        id: u32,
        /// DBC signal name.
        signal: &'static str,
        /// One-line reason.
        reason: &'static str,
    },
}

/// A content rule broken by a frame or message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Violation {
    pub(crate) signal: &'static str,
    pub(crate) reason: &'static str,
}

/// A [`Violation`] of `signal`.
pub(super) const fn violation(signal: &'static str, reason: &'static str) -> Violation {
    Violation { signal, reason }
}

impl From<Violation> for EncodeError {
    fn from(v: Violation) -> Self {
        Self::InvalidValue {
            signal: v.signal,
            reason: v.reason,
        }
    }
}

/// Errors found in an 8-byte payload of a known stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PayloadError {
    BadLength(usize),
    BadCrc,
    InverseMismatch,
    Invalid(Violation),
}

impl From<Violation> for PayloadError {
    fn from(v: Violation) -> Self {
        Self::Invalid(v)
    }
}

impl PayloadError {
    /// The error as reported for a frame with CAN ID `id`.
    pub(super) fn at(self, id: u32) -> DecodeError {
        match self {
            Self::BadLength(len) => DecodeError::BadLength { id, len },
            Self::BadCrc => DecodeError::BadCrc { id },
            Self::InverseMismatch => DecodeError::InverseMismatch { id },
            Self::Invalid(v) => DecodeError::InvalidValue {
                id,
                signal: v.signal,
                reason: v.reason,
            },
        }
    }
}
