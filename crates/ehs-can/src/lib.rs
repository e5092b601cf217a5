//! CAN bus abstraction for the ehsd 1 kHz real-time control thread.
//!
//! * [`Frame`]: a classic CAN 2.0 frame (`Copy`, no heap) implementing
//!   [`embedded_can::Frame`].
//! * [`CanBus`]: the non-blocking interface the control thread uses.
//! * [`SocketCanBus`]: a Linux SocketCAN raw socket with kernel receive filters
//!   and error frames mapped to [`BusState`].
//! * [`MemoryBus`]: a wait-free, allocation-free in-memory bus for tests and an
//!   in-process simulated plant.
//!
//! Neither [`CanBus::try_recv`] nor [`CanBus::send`] allocates or blocks, on the
//! success path or on the error path: [`BusError`] is `Copy`.

mod frame;
mod ifname;
mod memory;
mod socket;

pub use embedded_can::{self, ExtendedId, Id, StandardId};
pub use frame::{Frame, ParseFrameError};
pub use ifname::IfName;
pub use memory::{MemoryBus, MemoryBusEnd, StateHandle};
pub use socket::{OpenError, SocketCanBus};

/// A non-blocking CAN bus endpoint, as used once per control cycle.
pub trait CanBus {
    /// Takes the next received frame; `Ok(None)` when nothing is pending. Never blocks.
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError>;

    /// Queues `frame` for transmission. Never blocks: a full transmit queue is
    /// [`BusError::TxQueueFull`].
    fn send(&mut self, frame: &Frame) -> Result<(), BusError>;

    /// The bus state as last observed by this endpoint.
    fn state(&self) -> BusState;
}

/// The state of this node's CAN controller and link.
///
/// ISO 11898 error states; the driver's "error warning" level is still
/// error-active and is reported as [`BusState::ErrorActive`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BusState {
    /// Normal operation (including the error-warning level).
    ErrorActive,
    /// An error counter reached 128: the node may only send passive error flags.
    ErrorPassive,
    /// The transmit error counter exceeded 255: the controller is off the bus.
    BusOff,
    /// The network interface is administratively down.
    Down,
}

/// A per-cycle bus error. `Copy` and allocation-free.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BusError {
    /// The interface is down (ENETDOWN).
    #[error("interface {iface} is down")]
    Down {
        /// The interface.
        iface: IfName,
    },
    /// The controller is bus-off and cannot transmit.
    #[error("CAN interface {iface} is bus-off")]
    BusOff {
        /// The interface.
        iface: IfName,
    },
    /// The transmit queue is full (EAGAIN or ENOBUFS); the frame was not queued.
    #[error("transmit queue of CAN interface {iface} is full")]
    TxQueueFull {
        /// The interface.
        iface: IfName,
    },
    /// The other end of an in-memory bus was dropped.
    #[error("CAN bus {iface}: peer disconnected")]
    Disconnected {
        /// The bus end's name.
        iface: IfName,
    },
    /// Any other operating-system error.
    #[error("CAN interface {iface}: {errno}")]
    Os {
        /// The interface.
        iface: IfName,
        /// The error number.
        errno: nix::errno::Errno,
    },
}
