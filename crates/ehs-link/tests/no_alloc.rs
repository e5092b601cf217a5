//! The per-cycle calls of both links must not touch the heap.

use std::time::Duration;

use ehs_alloc_count::allocations_during;
use ehs_can::{BusState, MemoryBus};
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_protocol::{
    EStopCause, FaultCode, NodeState, ProtocolConfig, SensorFrame, SensorStatus, ValveMode,
};

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

#[test]
fn counting_allocator_sees_allocations() {
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn poll_and_send_do_not_allocate() {
    let cfg = ProtocolConfig::new(0.01);
    let (a, b) = MemoryBus::pair(64);
    let node_state = b.state_handle();
    let mut controller = ControllerLink::new(a, &cfg).expect("valid");
    let mut node = JointNodeLink::new(b, &cfg).expect("valid");
    let sensor = SensorFrame {
        status: SensorStatus::default(),
        angle_rad: Some(0.1),
        p1_pa: Some(5e6),
        p2_pa: Some(5e6),
    };
    let mut usable = 0u64;
    let allocations = allocations_during(|| {
        for cycle in 0..5_000u64 {
            let now = Duration::from_micros(cycle * 1000);
            let current = 0.001 * (cycle % 7) as f64;
            controller
                .send_command(current, ValveMode::Active, NodeState::Running)
                .expect("room");
            if node.poll(now).command.is_some() {
                usable += 1;
            }
            node.send_sensor(&sensor).expect("room");
            controller.poll(now);
            if cycle % 20 == 0 {
                controller
                    .send_heartbeat(NodeState::Running, FaultCode::NONE)
                    .expect("room");
                node.send_heartbeat(NodeState::Running, FaultCode::NONE)
                    .expect("room");
                node.send_emergency(FaultCode::JOINT_VALVE_OUTPUT, [0; 4])
                    .expect("room");
                controller
                    .send_estop(EStopCause::OperatorRequest, false)
                    .expect("room");
            }
            // Error paths must not allocate either.
            if cycle % 1000 == 0 {
                assert!(
                    controller
                        .send_command(1.0, ValveMode::Active, NodeState::Running)
                        .is_err()
                );
                node_state.set(BusState::BusOff);
                assert!(node.send_sensor(&sensor).is_err());
                node_state.set(BusState::ErrorActive);
            }
        }
    });
    assert_eq!(allocations, 0);
    assert_eq!(usable, 5_000);
    assert!(controller.latest_sensor().is_some());
}
