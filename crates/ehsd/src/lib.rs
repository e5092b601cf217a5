//! The ehsd daemon's building blocks: the allocation-free control core run by the
//! real-time thread each period.

pub mod bus;
pub mod control_socket;
pub mod core;
pub mod estimate_watch;
pub mod estimates;
pub mod rt;
pub mod sim;
pub mod supervisor;
pub mod telemetry;
