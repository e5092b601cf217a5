//! The control loop of `ehsd`: what the real-time thread does each period ([`core`]:
//! the allocation-free control core, one file per phase, each phase returning a value
//! the next one takes) and the loop that runs it on an absolute schedule with a
//! mid-period e-stop check ([`rt`]), over any `ehs_can::CanBus`, and the fixed-size
//! record each period leaves ([`telemetry`], [`estimates`]). Everything that closes a
//! loop around a joint, real or simulated, runs this loop: the daemon, and, with the
//! daemon's supervisor steps on the loop's thread ([`session`]), the simulated node's
//! closed-loop mode and the vcan tests.
//!
//! # Time
//!
//! The control path has one time type, [`std::time::Duration`] since the loop's first
//! reading of its control clock: from the clock reading in [`rt::run`] through
//! [`core::Timing`], the core's instants and ages, to `ehs_link::ControllerLink::poll`
//! and its arrival stamps (which are `Duration` already). Why `Duration`: the clocks
//! give integer nanoseconds, which it holds exactly; the link's stamps and the
//! protocol's timeouts (whole microseconds) are integers too, so an age is compared with
//! its timeout exactly (as `f64` seconds, rounding decided at the boundary whether a
//! timeout had passed, and the heartbeat went out every 20 or 21 periods), and an age
//! cannot come out negative. `f64` seconds appear only where a real number is consumed
//! (the trajectory's time, a fault's value, the telemetry record), converted from the
//! `Duration` and never back.

pub mod core;
pub mod estimates;
pub mod joints;
pub mod rt;
pub mod session;
pub mod telemetry;
