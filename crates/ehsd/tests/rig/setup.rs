//! What the loop rigs build before `ehsd::rt::run`: the simulated joint behind its bus,
//! a control core over a bus, and the loop's rings with the test's ends.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use ehs_control::ControllerParams;
use ehs_model::PlantParams;
use ehs_protocol::ProtocolConfig;
use ehs_rt::{SampleRecorder, SimulatedClock, sample_channel};
use ehs_safety::{LimitsParams, SafetyParams};
use ehs_trajectory::{Sine, Trajectory};
use ehsd::bus::ControlBus;
use ehsd::core::{Command, Core, CoreConfig, SharedTrajectory};
use ehsd::rt::{Channels, Reply, Update};
use ehsd::sim::SimBus;
use ehsd::telemetry::CycleRecord;
use rtrb::{Consumer, Producer, RingBuffer};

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
    let clock = SimulatedClock::new(0);
    let bus = SimBus::new(plant, &protocol(plant), PERIOD_S, 0.0, clock.clone()).expect("joint");
    (bus, clock)
}

/// A control core over `bus`: a gentle sine, quick arming, deadline faults off (the
/// loop rigs test what the loop does, not how fast the machine is).
pub fn core<B: ControlBus>(bus: B, plant: &PlantParams, estop: Arc<AtomicBool>) -> Core<B> {
    let link = ehs_link::ControllerLink::new(bus, &protocol(plant)).expect("protocol");
    // Gentle: a thousand category-0 stops in motion must not leave load pressure
    // (torque) beyond the limits for the next start.
    let sine: Arc<dyn Trajectory> = Arc::new(Sine::new(0.0, 2f64.to_radians(), 0.5).expect("sine"));
    Core::new(
        link,
        CoreConfig {
            period_s: PERIOD_S,
            plant: plant.clone(),
            controller: ControllerParams::default(),
            limits: LimitsParams::default().si(),
            // Few frames to arm: the trials are about what follows.
            safety: SafetyParams {
                arm_valid_frames: 5,
                ..SafetyParams::default()
            },
            blend_s: 0.2,
        },
        SharedTrajectory(sine),
        u32::MAX,
        estop,
    )
}

/// The test's ends of the loop's rings.
pub struct Ends {
    pub commands: Producer<(u64, Command)>,
    pub replies: Consumer<Reply>,
    pub updates: Producer<Update>,
    pub retired: Consumer<Update>,
    pub telemetry: Consumer<CycleRecord>,
    pub samples: SampleRecorder,
}

/// The loop's rings (`telemetry` records fit before the test must drain them).
pub fn rings(telemetry: usize) -> (Channels, Ends) {
    let (commands, commands_rx) = RingBuffer::new(16);
    let (replies_tx, replies) = RingBuffer::new(16);
    let (updates, updates_rx) = RingBuffer::new(4);
    let (retired_tx, retired) = RingBuffer::new(4);
    let (telemetry_tx, telemetry_rx) = RingBuffer::new(telemetry);
    let (sink, samples) = sample_channel(16).expect("sample channel");
    let channels = Channels {
        commands: commands_rx,
        replies: replies_tx,
        updates: updates_rx,
        retired: retired_tx,
        telemetry: telemetry_tx,
        samples: sink,
    };
    let ends = Ends {
        commands,
        replies,
        updates,
        retired,
        telemetry: telemetry_rx,
        samples,
    };
    (channels, ends)
}
