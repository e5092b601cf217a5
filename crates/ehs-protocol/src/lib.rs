//! CAN wire protocol of `ehsd`, the hydraulic hip exoskeleton controller.
//!
//! A pure, allocation-free codec for classic CAN frames (8 data bytes,
//! standard IDs, little-endian signals), each protected AUTOSAR E2E
//! Profile 2 style: byte 0 is a CRC-8/AUTOSAR over bytes 1..=7 and a
//! per-stream data ID chosen by the 4-bit alive counter in byte 1.
//!
//! - [`encode`] converts a [`Message`] in physical units (A, rad, Pa) into a
//!   sealed [`RawFrame`]; [`decode`] reads any [`embedded_can::Frame`] (a
//!   bus's own received frame, or a `RawFrame`) back into one.
//! - [`Receiver`] checks one stream: kind, ID, length, CRC, content and the
//!   alive-counter sequence, and counts every [`Classification`].
//! - [`ProtocolConfig`] is the daemon's `[bus]` TOML section; call
//!   [`ProtocolConfig::validate`] after loading it.
//! - Up to four joints (node ids 1..=4) share a bus, each with its own CAN
//!   IDs and data IDs: [`ProtocolConfig::for_node`] derives a joint's
//!   configuration, [`ProtocolConfig::validate_nodes`] checks the joints of
//!   one bus together.
//!
//! The wire format is specified in `docs/protocol.md` and `config/ehs.dbc`.
//!
//! ```
//! use ehs_protocol::{decode, encode, Message, NodeState, ProtocolConfig, ValveCommand, ValveMode};
//!
//! let cfg = ProtocolConfig::new(0.05); // 50 mA rated valve current
//! cfg.validate()?;
//! let cmd = Message::ValveCommand(ValveCommand {
//!     mode: ValveMode::Active,
//!     current_a: 0.0125,
//!     ttl_ms: cfg.command_ttl_ms(),
//!     supervisor: NodeState::Running,
//! });
//! let frame = encode(&cmd, 7, &cfg)?;
//! assert_eq!(decode(&frame, &cfg)?, (cmd, 7));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod codec;
mod config;
mod crc;
mod e2e;
mod frame;
mod message;
mod receiver;
mod sequence;
mod stream;

pub use codec::{DecodeError, EncodeError, decode, encode};
pub use config::{
    DataIdList, DataIds, Invalid, MAX_STANDARD_ID, MessageIds, NODE_ID_STRIDE, NODE_IDS,
    ProtocolConfig, Timing,
};
/// The frame vocabulary the decoder reads and [`RawFrame`] implements.
pub use embedded_can;
pub use frame::{FRAME_LEN, RawFrame};
pub use message::{
    EStop, EStopCause, EStopSource, Emergency, FaultCode, Heartbeat, Message, Node, NodeState,
    SensorFrame, SensorStatus, ValveCommand, ValveMode,
};
pub use receiver::{Classification, Receiver, Reception, RxCounters};
pub use stream::Stream;
