//! The node's loops must not touch the heap after start-up: its own step loop (late
//! wake-ups, coasting, recording, trace, faults), and the closed loop of `--bus memory`
//! (ehsd's control loop around the node, with recording and trace).

mod common;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ehs_can::MemoryBus;
use ehs_config::Config;
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_loop::core::{Core, CoreConfig, SharedTrajectory};
use ehs_loop::rt::Clocks;
use ehs_loop::session::{self, Ending};
use ehs_node::faults::FaultConfig;
use ehs_node::node::{JointNode, NodeOptions, STEP};
use ehs_node::record::{Logged, RecordingBus};
use ehs_node::run::{Served, TraceRow, TraceSink, Until, run_nodes};
use ehs_node::sim::{SimBus, SimJoint, SimOutputs};
use ehs_node::valve_fault::ValveFaults;
use ehs_protocol::ProtocolConfig;
use ehs_rt::{PeriodicTimer, SimulatedClock};

use common::StallingClock;

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

fn faults() -> FaultConfig {
    FaultConfig {
        drop_fraction: 0.01,
        jitter: STEP * 3,
        ..FaultConfig::default()
    }
}

#[test]
fn counting_allocator_sees_allocations() {
    let before = ehs_alloc_count::allocations();
    drop(std::hint::black_box(vec![1u8; 16]));
    assert!(ehs_alloc_count::allocations() > before);
}

#[test]
fn the_step_loop_with_late_wake_ups_recording_and_faults_does_not_allocate() {
    let config = Config::default();
    let cfg = ProtocolConfig::new(config.plant.rated_current);
    let options = NodeOptions {
        faults: faults(),
        valve_faults: ValveFaults {
            reversed_after: Some(Duration::from_millis(500)),
            stuck_after: Some(Duration::from_millis(700)),
        },
        ..NodeOptions::new(&cfg, 0.1745)
    };
    let node = JointNode::new(&config.plant, &cfg, &options).expect("valid");
    let (controller, b) = MemoryBus::pair(1 << 14);
    let (frames, mut frame_ring) = rtrb::RingBuffer::<Logged>::new(1 << 14);
    let (rows, mut row_ring) = rtrb::RingBuffer::<TraceRow>::new(1 << 12);
    let link = JointNodeLink::new(RecordingBus::new(b, Some(frames)), &cfg).expect("valid");
    let trace = TraceSink::new(Some(rows));
    let clock = StallingClock::new(5, 1_230_000);
    let mut timer = PeriodicTimer::with_clock(&clock, 100_000).expect("timer");
    let stop = AtomicBool::new(false);
    let until = Until {
        steps: Some(10_000),
        stop: &stop,
    };
    let mut served = [Served { node, link, trace }];
    let before = ehs_alloc_count::allocations();
    let counters = run_nodes(&mut served, &mut timer, until).expect("sim");
    let allocations = ehs_alloc_count::allocations() - before;
    let [Served { node, link, .. }] = served;
    assert_eq!(allocations, 0, "allocations in 1 s of node steps");
    // Every path ran: late wake-ups coasted over, frames merged, delayed, dropped, the
    // valve faults in force.
    assert!(counters.missed_deadlines > 1000, "{counters:?}");
    assert!(node.stats().merged_sensor_frames > 0);
    assert!(node.fault_stats().delayed > 0 && node.fault_stats().dropped > 0);
    assert!(node.valve_fault_status().stuck_opening_m.is_some());
    assert_eq!(link.bus().lost(), 0);
    assert!(frame_ring.pop().is_ok() && row_ring.pop().is_ok());
    drop(controller);
}

#[test]
fn the_closed_loop_with_recording_and_faults_does_not_allocate() {
    let config = Config::default();
    let cfg = config.protocol();
    let joint = SimJoint {
        initial_angle_rad: 0.1745,
        faults: faults(),
        ..SimJoint::new(&config.plant)
    };
    let (frames, mut frame_ring) = rtrb::RingBuffer::<Logged>::new(1 << 16);
    let (rows, mut row_ring) = rtrb::RingBuffer::<TraceRow>::new(1 << 12);
    let outputs = SimOutputs {
        frames: Some(frames),
        trace: TraceSink::new(Some(rows)),
    };
    let clock = SimulatedClock::new(0);
    let bus = SimBus::with_outputs(&joint, &cfg, 1e-3, clock.clone(), outputs).expect("joint");
    let truth = bus.truth();
    let trajectory = config
        .reference
        .trajectory
        .build_within(&config.reference, &config.path_limits())
        .expect("trajectory");
    let mut core = Core::new(
        ControllerLink::new(bus, &cfg).expect("link"),
        CoreConfig::from_config(&config),
        SharedTrajectory(Arc::from(trajectory)),
        config.realtime.max_consecutive_overruns,
        Arc::new(AtomicBool::new(false)),
    );
    core.set_truth(truth);
    let clocks = Clocks {
        wall: clock.clone(),
        control: clock,
    };
    // From the first period's record to the last: everything the loop does after
    // start-up, arming, starting and running included.
    let count = || {
        (
            ehs_alloc_count::allocations(),
            ehs_alloc_count::deallocations(),
        )
    };
    let mut first = None;
    let mut last = (0, 0);
    let stop = AtomicBool::new(false);
    let outcome = session::run(core, clocks, &config.realtime, 3.0, &stop, |_| {
        last = count();
        first.get_or_insert(last);
    })
    .expect("simulated time");
    let first = first.expect("records");
    assert_eq!(
        (last.0 - first.0, last.1 - first.1),
        (0, 0),
        "allocations and frees in 3 s of closed loop"
    );
    assert_eq!(outcome.ending, Ending::Completed);
    let bus = outcome.exit.joints.first().link().bus();
    assert_eq!(bus.node_link().bus().lost(), 0);
    assert!(bus.node().fault_stats().delayed > 0);
    // 3000 commands, ~2970 sensor frames (1 % dropped), 2 x 150 heartbeats.
    assert!(
        frame_ring.slots() > 6_200,
        "{} frames recorded",
        frame_ring.slots()
    );
    assert_eq!(row_ring.slots(), 3000);
    assert!(frame_ring.pop().is_ok() && row_ring.pop().is_ok());
}
