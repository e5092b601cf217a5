//! `ehs-node`, the simulated valve/joint node of the ehsd hip actuator.
//!
//! - [`node::JointNode`]: the node itself, stepped every 100 us without real
//!   time (testable): valve commands checked by the protocol's receivers,
//!   the command deadman, the controller's heartbeat ([`heartbeat_watch`]),
//!   e-stops, the nonlinear plant of `ehs-model`
//!   integrated per step, the configured dead time on what it reports, and
//!   sensor, heartbeat and emergency frames.
//! - [`faults`]: fault injection on its transmissions; [`valve_fault`]: a
//!   reversed or stuck valve, injected into the plant.
//! - [`run`]: the node's own real-time step loop on a bus (`ehs_rt::PeriodicTimer`:
//!   missed steps are integrated, never burst onto the bus).
//! - [`sim`]: the node behind a bus on a control loop's simulated time, in lock-step
//!   (`ehsd`'s sim backend; the closed-loop mode of the binary, which runs `ehsd`'s own
//!   control loop, `ehs-loop`, around it: this library does not depend on the loop).
//! - [`record`]: candump-format recording and traces without blocking the
//!   loop; [`report`]: the end-of-run stats.
//!
//! Usage of the binary: `docs/ehs-node.md`.

pub mod clock;
pub mod faults;
pub mod heartbeat_watch;
pub mod node;
mod node_options;
mod node_stats;
pub mod record;
pub mod report;
pub mod run;
pub mod sim;
pub mod valve_fault;
