//! `ControllerLink` and `JointNodeLink` over vcan0: the per-cycle path of
//! the CAN link (command and sensor frame encoded, sent, drained and
//! classified) on a real SocketCAN stack, without allocating.
//! Run with `cargo xtask vcan-test`.

use std::time::{Duration, Instant};

use ehs_can::SocketCanBus;
use ehs_link::{ControllerLink, JointNodeLink, controller_receive_ids, joint_receive_ids};
use ehs_protocol::{NodeState, ProtocolConfig, SensorFrame, SensorStatus, Stream, ValveMode};
use ehs_vcan_tests::VCAN0;

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

const CYCLES: u32 = 2000;
/// How long one frame may take to arrive over vcan, even under emulation.
const ARRIVAL_TIMEOUT: Duration = Duration::from_secs(2);

#[test]
fn link_cycles_over_socketcan_are_all_usable_and_allocate_nothing() {
    let cfg = ProtocolConfig::new(0.01);
    let open =
        |ids: &[ehs_can::Id]| SocketCanBus::open(VCAN0, ids).unwrap_or_else(|e| panic!("{e}"));
    let mut controller =
        ControllerLink::new(open(&controller_receive_ids(&cfg)), &cfg).expect("valid config");
    let mut node = JointNodeLink::new(open(&joint_receive_ids(&cfg)), &cfg).expect("valid config");
    let sensor = SensorFrame {
        status: SensorStatus::default(),
        angle_rad: Some(0.1745),
        p1_pa: Some(5.17e6),
        p2_pa: Some(4.83e6),
    };
    let start = Instant::now();
    let before = ehs_alloc_count::allocations();
    for cycle in 0..CYCLES {
        let now = Duration::from_millis(u64::from(cycle));
        let current_a = 1e-4 * f64::from(cycle % 50);
        controller
            .send_command(current_a, ValveMode::Active, NodeState::Running)
            .expect("send command");
        let deadline = Instant::now() + ARRIVAL_TIMEOUT;
        let command = loop {
            if let Some(c) = node.poll(now).command {
                break c;
            }
            assert!(Instant::now() < deadline, "cycle {cycle}: no command");
        };
        assert!((command.current_a - current_a).abs() <= 0.01 / 16384.0);
        node.send_sensor(&sensor).expect("send sensor");
        while controller.poll(now).sensor.is_none() {
            assert!(Instant::now() < deadline, "cycle {cycle}: no sensor frame");
        }
    }
    let allocations = ehs_alloc_count::allocations() - before;
    let elapsed = start.elapsed();
    println!(
        "{CYCLES} link cycles over {VCAN0} in {elapsed:?}: {:?} per cycle (functional under emulation)",
        elapsed / CYCLES
    );
    assert_eq!(allocations, 0, "allocations in {CYCLES} cycles");
    let commands = node.counters(Stream::ValveCommand).expect("received");
    let sensors = controller.counters(Stream::Sensor).expect("received");
    for c in [commands, sensors] {
        assert_eq!(c.initial + c.ok, u64::from(CYCLES), "{c:?}");
    }
    assert_eq!(
        controller.sent(Stream::ValveCommand),
        Some(u64::from(CYCLES))
    );
    assert_eq!(node.link_counters().frames, u64::from(CYCLES));
}
