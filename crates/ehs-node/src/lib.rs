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
//! - [`run`]: real-time (absolute CLOCK_MONOTONIC sleeps) and simulated
//!   loops, alone on a bus or closed around [`controller::LoopController`]
//!   on the in-memory bus.
//! - [`record`]: candump-format recording and traces without blocking the
//!   loop.
//!
//! Usage of the binary: `docs/ehs-node.md`.

pub mod clock;
pub mod controller;
pub mod faults;
pub mod heartbeat_watch;
pub mod node;
mod node_options;
pub mod record;
pub mod report;
pub mod run;
pub mod valve_fault;
