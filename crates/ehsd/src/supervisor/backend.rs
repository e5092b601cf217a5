//! The daemon's backends as the control thread sees them: a bus and the clock the
//! control acts on. `socketcan`: the interface, on the monotonic clock. `sim`: the
//! simulated joint behind a bus (`ehs_node::sim::SimBus`), on simulated time that the
//! control loop moves one period per cycle.
//!
//! Each backend has its own types; [`start`] opens the configured one and starts the
//! control thread on it through one generic function (`threads::spawn_control`),
//! instantiated once per backend: the loop is compiled for each, with no dynamic
//! dispatch and no forwarding on the real-time path.

use std::sync::Arc;
use std::time::Duration;

use anyhow::{Result, anyhow};
use ehs_can::SocketCanBus;
use ehs_config::{Backend, Config};
use ehs_link::controller_receive_ids;
use ehs_loop::core::SharedTrajectory;
use ehs_loop::rt::{Channels, Shared};
use ehs_node::sim::{SimBus, SimJoint};
use ehs_node::valve_fault::ValveFaults;
use ehs_rt::{MonotonicClock, SimulatedClock};

use super::threads::{self, ControlThread};

/// Opens the configured backend, builds the control core over its bus and starts the
/// control thread on its control clock (see `threads::spawn_control`); whether the run
/// is degraded.
pub(crate) fn start(
    config: &Config,
    trajectory: &SharedTrajectory,
    channels: Channels,
    shared: &Arc<Shared>,
) -> Result<(ControlThread, bool)> {
    let protocol = config.protocol();
    match config.bus.backend {
        Backend::Sim => {
            let clock = SimulatedClock::new(0);
            let bus = SimBus::new(
                &sim_joint(config),
                &protocol,
                config.controller.period_s,
                clock.clone(),
            )
            .map_err(|e| anyhow!("cannot start the simulated joint: {e}"))?;
            let truth = bus.truth();
            let mut core = threads::control_core(config, trajectory, shared, bus)?;
            core.set_truth(truth);
            threads::spawn_control(core, clock, config, channels, shared)
        }
        Backend::Socketcan => {
            let ids = controller_receive_ids(&protocol);
            let bus = SocketCanBus::open(&config.bus.interface, &ids)?;
            let core = threads::control_core(config, trajectory, shared, bus)?;
            threads::spawn_control(core, MonotonicClock, config, channels, shared)
        }
    }
}

/// The sim backend's joint: `[plant]`, or the `[sim] plant_file`'s, with the `[sim]`
/// valve faults, at rest at 0 rad.
pub fn sim_joint(config: &Config) -> SimJoint {
    let sim = &config.sim;
    let at = |s: Option<f64>| s.and_then(|s| Duration::try_from_secs_f64(s).ok());
    SimJoint {
        valve_faults: ValveFaults {
            reversed_after: at(sim.reversed_valve_after_s),
            stuck_after: at(sim.stuck_valve_after_s),
        },
        ..SimJoint::new(sim.joint_plant(&config.plant))
    }
}
