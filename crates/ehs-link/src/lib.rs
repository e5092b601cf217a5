//! The ehsd CAN protocol endpoints over any [`CanBus`](ehs_can::CanBus):
//! [`ControllerLink`] (the controller daemon's side) and [`JointNodeLink`]
//! (the valve/joint node's side), both a [`Link`] with their own [`Role`].
//!
//! Each link owns its bus, one [`ehs_protocol::Receiver`] per stream it
//! receives and one alive counter per stream it sends. `poll` drains the
//! pending frames without blocking (at most [`MAX_FRAMES_PER_POLL`] per call),
//! classifies each with the right receiver and keeps the newest usable data
//! with its arrival time; the `send_*` methods encode, seal and queue one
//! frame. After construction nothing allocates, locks or blocks, so both are
//! meant for a 1 kHz real-time thread; the role is a type parameter, so
//! nothing is dispatched dynamically either.
//!
//! Plausibility of values (range, rate, NaN-coded) is the caller's job: the
//! links pass the decoded values and status bits on unchanged.
//!
//! Files: `link.rs` is what both ends share, `controller.rs` and `node.rs`
//! what is particular to each; `receivers.rs` routes received frames to their
//! receivers, `outbox.rs` keeps the alive counters of the sent streams,
//! `estops.rs` the e-stops received.

mod controller;
mod error;
mod estops;
mod link;
mod node;
mod outbox;
mod receivers;
mod role;
mod stamped;

pub use controller::{ControllerEnd, ControllerLink, ControllerPoll, controller_receive_ids};
pub use error::LinkError;
pub use link::Link;
pub use node::{JointNodeEnd, JointNodeLink, NodePoll, joint_receive_ids};
pub use receivers::LinkCounters;
pub use role::Role;
pub use stamped::Stamped;

/// Most frames one `poll` drains, which bounds its run time while another
/// node floods the bus; a poll that stops there reports `truncated`.
pub const MAX_FRAMES_PER_POLL: usize = 64;
