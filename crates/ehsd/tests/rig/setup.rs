//! What the loop rigs build before `ehs_loop::rt::run`: the simulated joint behind its bus,
//! a control core over a bus, and the loop's rings.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use ehs_can::CanBus;
use ehs_control::ControllerParams;
use ehs_loop::core::{Core, CoreConfig, SharedTrajectory};
use ehs_loop::rt::{Channels, Ends};
use ehs_model::PlantParams;
use ehs_node::sim::{SimBus, SimJoint};
use ehs_protocol::ProtocolConfig;
use ehs_rt::SimulatedClock;
use ehs_safety::{LimitsParams, SafetyParams};
use ehs_trajectory::{Sine, Trajectory};

pub const PERIOD_S: f64 = 1e-3;
pub const PERIOD_NS: u64 = 1_000_000;

/// The plant of the loop rigs: the paper's 0.1 s dead time.
pub fn plant() -> PlantParams {
    PlantParams {
        dead_time_s: 0.1,
        ..PlantParams::default()
    }
}

/// The protocol for `plant`.
pub fn protocol(plant: &PlantParams) -> ProtocolConfig {
    ProtocolConfig::new(plant.rated_current)
}

/// The simulated joint at rest at 0 rad behind its bus, on simulated time from 0.
pub fn joint(plant: &PlantParams) -> (SimBus, SimulatedClock) {
    sim_joint(&SimJoint::new(plant), &protocol(plant))
}

/// `joint` behind its bus on simulated time from 0, with the protocol `protocol`.
pub fn sim_joint(joint: &SimJoint, protocol: &ProtocolConfig) -> (SimBus, SimulatedClock) {
    let clock = SimulatedClock::new(0);
    let bus = SimBus::new(joint, protocol, PERIOD_S, clock.clone()).expect("joint");
    (bus, clock)
}

/// The loop rigs' core settings for the nominal `plant`: default gains and limits,
/// quick arming (5 frames: the trials are about what follows), a 0.2 s blend.
pub fn core_config(plant: &PlantParams) -> CoreConfig {
    CoreConfig {
        period_s: PERIOD_S,
        plant: plant.clone(),
        controller: ControllerParams::default(),
        limits: LimitsParams::default().si(),
        safety: SafetyParams {
            arm_valid_frames: 5,
            ..SafetyParams::default()
        },
        blend_s: 0.2,
        mounting: ehs_model::Mounting::IDENTITY,
    }
}

/// A gentle sine: a thousand category-0 stops in motion must not leave load pressure
/// (torque) beyond the limits for the next start.
pub fn gentle_sine() -> SharedTrajectory {
    let sine: Arc<dyn Trajectory> = Arc::new(Sine::new(0.0, 2f64.to_radians(), 0.5).expect("sine"));
    SharedTrajectory(sine)
}

/// A control core over `bus`: a gentle sine, quick arming, deadline faults off (the
/// loop rigs test what the loop does, not how fast the machine is).
pub fn core<B: CanBus>(bus: B, plant: &PlantParams, estop: Arc<AtomicBool>) -> Core<B> {
    core_with(bus, core_config(plant), gentle_sine(), estop)
}

/// A control core over `bus` with `cfg` and `trajectory`, deadline faults off.
pub fn core_with<B: CanBus>(
    bus: B,
    cfg: CoreConfig,
    trajectory: SharedTrajectory,
    estop: Arc<AtomicBool>,
) -> Core<B> {
    let link = ehs_link::ControllerLink::new(bus, &protocol(&cfg.plant)).expect("protocol");
    Core::new(link, cfg, trajectory, u32::MAX, estop)
}

/// The loop's rings (`telemetry` records fit before the test must drain them).
pub fn rings(telemetry: usize) -> (Channels, Ends) {
    ehs_loop::rt::rings(16, 4, telemetry).expect("rings")
}
