//! The ehsd daemon's building blocks: the supervisor (with the control socket's
//! handler), the dead-time watch. The control loop itself is `ehs-loop`; the simulated
//! joint's bus of the sim backend is `ehs_node::sim`.

pub mod control_socket;
pub mod estimate_watch;
pub mod supervisor;
