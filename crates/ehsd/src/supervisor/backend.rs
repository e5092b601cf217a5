//! The daemon's backends as the control thread sees them: a bus and the clock the
//! control acts on. `socketcan`: the interface, on the monotonic clock. `sim`: the
//! simulated joint behind a bus ([`SimBus`]), on simulated time that the control loop
//! moves one period per cycle. Static dispatch, no allocation after start-up.

use std::time::Duration;

use anyhow::{Result, anyhow};
use ehs_can::{BusError, BusState, CanBus, Frame, SocketCanBus};
use ehs_config::{Backend, Config};
use ehs_link::controller_receive_ids;
use ehs_node::valve_fault::ValveFaults;
use ehs_rt::{Clock, MonotonicClock, SimulatedClock};
use nix::errno::Errno;

use crate::sim::{SimBus, SimJoint};

/// One of the daemon's buses.
pub enum DaemonBus {
    /// A SocketCAN interface.
    Socket(SocketCanBus),
    /// The simulated joint.
    Sim(Box<SimBus>),
}

/// The clock the control acts on: the monotonic clock on a real bus, simulated time for
/// the simulated joint.
#[derive(Clone, Debug)]
pub enum DaemonClock {
    /// `CLOCK_MONOTONIC`.
    Monotonic(MonotonicClock),
    /// Simulated time, shared with the [`SimBus`].
    Simulated(SimulatedClock),
}

/// Opens the configured backend: its bus and its control clock.
pub fn open(config: &Config) -> Result<(DaemonBus, DaemonClock)> {
    let protocol = config.protocol();
    match config.bus.backend {
        Backend::Sim => {
            let clock = SimulatedClock::new(0);
            let joint = SimBus::new(
                &sim_joint(config),
                &protocol,
                config.controller.period_s,
                clock.clone(),
            )
            .map_err(|e| anyhow!("cannot start the simulated joint: {e}"))?;
            Ok((
                DaemonBus::Sim(Box::new(joint)),
                DaemonClock::Simulated(clock),
            ))
        }
        Backend::Socketcan => {
            let ids = controller_receive_ids(&protocol);
            let bus = SocketCanBus::open(&config.bus.interface, &ids)?;
            Ok((
                DaemonBus::Socket(bus),
                DaemonClock::Monotonic(MonotonicClock),
            ))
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

impl DaemonBus {
    /// The simulated joint's true angle, for the loop's record (`None` on a real bus).
    pub fn truth(&self) -> Option<std::sync::Arc<ehs_rt::SharedF64>> {
        match self {
            Self::Socket(_) => None,
            Self::Sim(b) => Some(b.truth()),
        }
    }
}

impl CanBus for DaemonBus {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        match self {
            Self::Socket(b) => b.try_recv(),
            Self::Sim(b) => b.try_recv(),
        }
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        match self {
            Self::Socket(b) => b.send(frame),
            Self::Sim(b) => b.send(frame),
        }
    }

    fn state(&self) -> BusState {
        match self {
            Self::Socket(b) => b.state(),
            Self::Sim(b) => b.state(),
        }
    }
}

impl Clock for DaemonClock {
    fn now_ns(&self) -> Result<u64, Errno> {
        match self {
            Self::Monotonic(c) => c.now_ns(),
            Self::Simulated(c) => c.now_ns(),
        }
    }

    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        match self {
            Self::Monotonic(c) => c.sleep_until_ns(deadline_ns),
            Self::Simulated(c) => c.sleep_until_ns(deadline_ns),
        }
    }
}
