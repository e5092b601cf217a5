//! Why a link could not send.

use ehs_can::BusError;
use ehs_protocol::EncodeError;

/// A per-cycle link error. `Copy` and allocation-free.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// The message could not be encoded (value out of range, NaN, ...).
    #[error("cannot encode {stream}: {source}")]
    Encode {
        /// DBC message name of the stream.
        stream: &'static str,
        /// Why.
        source: EncodeError,
    },
    /// This endpoint does not transmit that stream.
    #[error("this endpoint does not transmit {stream}")]
    NotTransmitted {
        /// DBC message name of the stream.
        stream: &'static str,
    },
    /// The bus refused the frame.
    #[error(transparent)]
    Bus(#[from] BusError),
}
