//! The control loop of `ehsd`: what the real-time thread does each period ([`core`]:
//! the allocation-free control core, one file per phase) and the loop that runs it on an
//! absolute schedule with a mid-period e-stop check ([`rt`]), over any `ehs_can::CanBus`,
//! and the fixed-size record each period leaves ([`telemetry`], [`estimates`]).
//! Everything that closes a loop around a joint, real or simulated, runs this loop: the
//! daemon, and, with the daemon's supervisor steps on the loop's thread ([`session`]),
//! the simulated node's closed-loop mode and the vcan tests.

pub mod core;
pub mod estimates;
pub mod rt;
pub mod session;
pub mod telemetry;
