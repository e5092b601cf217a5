//! Phase 2, the bus drain, and the inbox both drains of a period fill: the period's own
//! at its start and the e-stop check's at its middle. The period takes the inbox whole;
//! the mid-period check takes only the e-stop, leaving the frames for the next period
//! as if they had arrived then.

use std::time::Duration;

use ehs_can::CanBus;
use ehs_link::ControllerPoll;
use ehs_protocol::SensorFrame;

use super::Core;

/// What the bus brought since the last period took it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Inbox {
    /// The newest usable sensor frame.
    pub sensor: Option<SensorFrame>,
    /// Frames drained that were not usable.
    pub rejected: usize,
    /// An engaged e-stop frame arrived.
    pub estop_engaged: bool,
}

impl Inbox {
    /// Adds one drain's frames: a newer sensor frame replaces an older one.
    fn add(&mut self, poll: &ControllerPoll) {
        if poll.sensor.is_some() {
            self.sensor = poll.sensor;
        }
        self.rejected += poll.rejected;
        self.estop_engaged |= poll.estop.is_some_and(|e| e.engaged);
    }
}

impl<B: CanBus> Core<B> {
    /// Drains the bus without blocking into the inbox (frames stamped `now`).
    fn drain_bus(&mut self, now: Duration) {
        let poll = self.link.poll(now);
        self.inbox.add(&poll);
    }

    /// Drains the bus and takes everything that arrived since the last period.
    pub(super) fn take_inbox(&mut self, now: Duration) -> Inbox {
        self.drain_bus(now);
        std::mem::take(&mut self.inbox)
    }

    /// Drains the bus and takes only whether an engaged e-stop frame arrived.
    pub(crate) fn take_estop_frame(&mut self, now: Duration) -> bool {
        self.drain_bus(now);
        std::mem::take(&mut self.inbox.estop_engaged)
    }
}
