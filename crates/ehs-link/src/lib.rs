//! The ehsd CAN protocol endpoints over any [`CanBus`]: [`ControllerLink`]
//! (the controller daemon's side) and [`JointNodeLink`] (the valve/joint
//! node's side).
//!
//! Each link owns its bus, one [`ehs_protocol::Receiver`] per stream it
//! receives and one alive counter per stream it sends. `poll` drains the
//! pending frames without blocking (at most [`MAX_FRAMES_PER_POLL`] per call),
//! classifies each with the right receiver and keeps the newest usable data
//! with its arrival time; the `send_*` methods encode, seal and queue one
//! frame. After construction nothing allocates, locks or blocks, so both are
//! meant for a 1 kHz real-time thread.
//!
//! Plausibility of values (range, rate, NaN-coded) is the caller's job: the
//! links pass the decoded values and status bits on unchanged.

mod controller;
mod endpoint;
mod frame;
mod inbox;
mod node;

use std::time::Duration;

use ehs_can::BusError;
use ehs_protocol::{Classification, EncodeError};

pub use controller::{ControllerLink, ControllerPoll, controller_receive_ids};
pub use frame::{frame_view, to_can_frame};
pub use inbox::LinkCounters;
pub use node::{JointNodeLink, NodePoll, joint_receive_ids};

/// Most frames one `poll` drains, which bounds its run time while another
/// node floods the bus; a poll that stops there reports `truncated`.
pub const MAX_FRAMES_PER_POLL: usize = 64;

/// A received value with its arrival time and sequence classification.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stamped<T> {
    /// The decoded value.
    pub value: T,
    /// The `now` of the poll that drained it (monotonic time).
    pub received_at: Duration,
    /// How its receiver classified it.
    pub class: Classification,
}

impl<T> Stamped<T> {
    pub(crate) fn new(value: T, received_at: Duration, class: Classification) -> Self {
        Self {
            value,
            received_at,
            class,
        }
    }
}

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
