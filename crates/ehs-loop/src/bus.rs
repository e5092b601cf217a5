//! What the control thread needs of its bus: a [`CanBus`], and what a bus with a
//! simulated joint behind it can tell beyond the frames (for telemetry only).

use ehs_can::{CanBus, MemoryBusEnd, SocketCanBus};

/// A bus the control thread drives.
pub trait ControlBus: CanBus {
    /// The joint's true (undelayed) angle, rad, where the bus knows it (a simulated
    /// joint behind it); `None`, the default, on a real bus. Telemetry only: the control
    /// acts on the frames.
    fn true_angle_rad(&self) -> Option<f64> {
        None
    }
}

impl ControlBus for SocketCanBus {}

impl ControlBus for MemoryBusEnd {}
