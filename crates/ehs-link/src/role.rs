//! What makes the two ends of the link differ: who they speak for and which
//! streams they receive and send.

use core::fmt::Debug;

use ehs_protocol::{EStopSource, Node, Stream};

/// Streams every end receives: the peer's cyclic data, heartbeat and
/// emergencies, and the e-stops of the three other sources.
pub(crate) const RX_STREAMS: usize = 6;
/// Streams every end sends: its cyclic data, heartbeat, e-stop and
/// emergencies.
pub(crate) const TX_STREAMS: usize = 4;

mod sealed {
    pub trait Sealed {}
    impl Sealed for crate::ControllerEnd {}
    impl Sealed for crate::JointNodeEnd {}
}

/// One end of the link ([`ControllerEnd`](crate::ControllerEnd) or
/// [`JointNodeEnd`](crate::JointNodeEnd)): its identity on the bus, and (as
/// the value) the newest peer data it keeps between polls. Sealed.
pub trait Role: Default + Debug + sealed::Sealed {
    /// The node whose heartbeats and emergencies this end sends.
    const NODE: Node;
    /// The source of this end's e-stop frames.
    const ESTOP_SOURCE: EStopSource;
    /// The streams this end receives.
    const RX: [Stream; RX_STREAMS];
    /// The streams this end sends.
    const TX: [Stream; TX_STREAMS];
}
