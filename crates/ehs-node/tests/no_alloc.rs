//! The per-step paths of the node, the stand-in controller, the recording
//! bus and the trace must not touch the heap.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ehs_can::MemoryBus;
use ehs_config::Config;
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_node::clock::Ticker;
use ehs_node::controller::LoopController;
use ehs_node::faults::FaultConfig;
use ehs_node::node::{JointNode, NodeOptions, STEP};
use ehs_node::record::{Logged, RecordingBus};
use ehs_node::run::{TraceRow, TraceSink, Until, run_closed_loop};
use ehs_node::valve_fault::ValveFaults;
use ehs_protocol::{NodeState, ProtocolConfig};

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

#[test]
fn counting_allocator_sees_allocations() {
    let before = ehs_alloc_count::allocations();
    drop(std::hint::black_box(vec![1u8; 16]));
    assert!(ehs_alloc_count::allocations() > before);
}

#[test]
fn the_closed_loop_with_recording_and_faults_does_not_allocate() {
    let config = Config::default();
    let cfg = ProtocolConfig::new(config.plant.rated_current);
    let options = NodeOptions {
        faults: FaultConfig {
            drop_fraction: 0.01,
            jitter: STEP * 3,
            ..FaultConfig::default()
        },
        // Late in the run: the valve-fault paths run, and the (robust) stand-in
        // controller has not yet lost the joint to them.
        valve_faults: ValveFaults {
            reversed_after: Some(Duration::from_millis(2_900)),
            stuck_after: Some(Duration::from_millis(2_700)),
        },
        ..NodeOptions::new(&cfg, 0.1745)
    };
    let mut node = JointNode::new(&config.plant, &cfg, &options).expect("valid");
    let mut controller = LoopController::new(&config, &cfg).expect("valid");
    let (a, b) = MemoryBus::pair(1024);
    let (frames, mut frame_ring) = rtrb::RingBuffer::<Logged>::new(1 << 16);
    let (rows, mut row_ring) = rtrb::RingBuffer::<TraceRow>::new(1 << 12);
    let mut node_link =
        JointNodeLink::new(RecordingBus::new(b, Some(frames)), &cfg).expect("valid");
    let mut controller_link = ControllerLink::new(a, &cfg).expect("valid");
    let mut trace = TraceSink::new(Some(rows));
    let mut ticker = Ticker::simulated(STEP);
    let stop = AtomicBool::new(false);
    let until = Until {
        steps: Some(30_000),
        stop: &stop,
    };
    let before = ehs_alloc_count::allocations();
    let tracking = run_closed_loop(
        &mut node,
        &mut node_link,
        &mut controller,
        &mut controller_link,
        10,
        &mut ticker,
        until,
        &mut trace,
    )
    .expect("simulated time");
    let allocations = ehs_alloc_count::allocations() - before;
    assert_eq!(allocations, 0, "allocations in 3 s of closed loop");
    assert_eq!(
        controller.state(),
        NodeState::Running,
        "{:?}",
        controller.fault()
    );
    assert!(node.valve_fault_status().stuck_opening_m.is_some());
    assert!(tracking.samples >= 1999);
    assert_eq!(node_link.bus().lost(), 0);
    // 3000 commands, ~2970 sensor frames (1 % dropped), 2 x 150 heartbeats.
    assert!(
        frame_ring.slots() > 6_200,
        "{} frames recorded",
        frame_ring.slots()
    );
    assert_eq!(row_ring.slots(), 3000);
    assert!(frame_ring.pop().is_ok() && row_ring.pop().is_ok());
    assert!(node.fault_stats().delayed > 0);
}
