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
use ehs_loop::joints::Joints;
use ehs_loop::rt::{Channels, Shared};
use ehs_node::sim::{SimBus, SimJoint};
use ehs_node::valve_fault::ValveFaults;
use ehs_rt::{MonotonicClock, SimulatedClock};

use super::threads::{self, ControlThread};

/// Opens the configured backend, builds every joint's control core over its bus (in
/// configuration order, each with its trajectory of `trajectories`) and starts the
/// control thread on them and its control clock (see `threads::spawn_control`); whether
/// the run is degraded.
pub(crate) fn start(
    config: &Config,
    trajectories: &[SharedTrajectory],
    channels: Channels,
    shared: &Arc<Shared>,
) -> Result<(ControlThread, bool)> {
    let joints = config.joints().iter().zip(trajectories);
    match config.bus.backend {
        Backend::Sim => {
            let clock = SimulatedClock::new(0);
            let mut cores = Vec::new();
            for (joint, trajectory) in joints {
                let protocol = config.protocol_for(joint)?;
                let bus = SimBus::new(
                    &sim_joint(&config.joint_view(joint)),
                    &protocol,
                    config.controller.period_s,
                    clock.clone(),
                )
                .map_err(|e| anyhow!("cannot start the simulated joint '{}': {e}", joint.name))?;
                let truth = bus.truth();
                let mut core =
                    threads::control_core(config, joint, &protocol, trajectory, shared, bus)?;
                core.set_truth(truth);
                cores.push(core);
            }
            threads::spawn_control(Joints::new(cores)?, clock, config, channels, shared)
        }
        Backend::Socketcan => {
            let mut cores = Vec::new();
            for (joint, trajectory) in joints {
                let protocol = config.protocol_for(joint)?;
                let ids = controller_receive_ids(&protocol);
                let bus = SocketCanBus::open(&joint.interface, &ids)?;
                cores.push(threads::control_core(
                    config, joint, &protocol, trajectory, shared, bus,
                )?);
            }
            threads::spawn_control(
                Joints::new(cores)?,
                MonotonicClock,
                config,
                channels,
                shared,
            )
        }
    }
}

/// The sim backend's joint of `config` (a joint's view, `Config::joint_view`): its
/// `[plant]`, or its `[sim] plant_file`'s, with its `[sim]` valve faults, at rest at
/// 0 rad.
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
