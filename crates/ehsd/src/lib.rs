//! The ehsd daemon's building blocks: the allocation-free control core run by the
//! real-time thread each period.

pub mod backend;
pub mod bus;
pub mod control_socket;
pub mod core;
pub mod estimate_watch;
pub mod estimates;
pub mod plots;
mod records;
pub mod rt;
pub mod sim;
mod startup;
pub mod summary;
pub mod supervisor;
pub mod telemetry;
