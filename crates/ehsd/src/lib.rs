//! The ehsd daemon's building blocks: the simulated joint's bus, the supervisor (with
//! the control socket's handler), the dead-time watch. The control loop itself is
//! `ehs-loop`.

pub mod control_socket;
pub mod estimate_watch;
pub mod sim;
pub mod supervisor;
