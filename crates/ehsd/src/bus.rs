//! The bus the control thread talks to: a SocketCAN interface or the in-process memory
//! bus of the simulated joint.

use ehs_can::{BusError, BusState, CanBus, Frame, MemoryBusEnd, SocketCanBus};

/// One of the daemon's backends' buses (static dispatch, no allocation).
pub enum DaemonBus {
    /// A SocketCAN interface.
    Socket(SocketCanBus),
    /// The controller's end of the simulated joint's memory bus.
    Memory(MemoryBusEnd),
}

impl CanBus for DaemonBus {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        match self {
            Self::Socket(b) => b.try_recv(),
            Self::Memory(b) => b.try_recv(),
        }
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        match self {
            Self::Socket(b) => b.send(frame),
            Self::Memory(b) => b.send(frame),
        }
    }

    fn state(&self) -> BusState {
        match self {
            Self::Socket(b) => b.state(),
            Self::Memory(b) => b.state(),
        }
    }
}
