//! A counting global allocator proves that the control core's period allocates nothing
//! after start-up: running, stopping, faulting, e-stop checks.

mod rig;

use ehs_alloc_count::allocations;
use ehsd::core::{Command, Timing};
use rig::{PERIOD_S, Rig};

#[global_allocator]
static GLOBAL: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

/// One period like `Rig::step`, counting only the core's own allocations.
fn counted_period(rig: &mut Rig) -> u64 {
    let seen = rig.delay.push(rig.plant.state());
    let (p1, p2) = ehs_model::chamber_pressures_pa(seen.pl_pa, rig.params.Ps, rig.params.eta);
    let frame = ehs_protocol::SensorFrame {
        status: Default::default(),
        angle_rad: Some(seen.theta_rad),
        p1_pa: Some(p1.max(0.0)),
        p2_pa: Some(p2.max(0.0)),
    };
    rig.node.send_sensor(&frame).expect("fits");
    if ((rig.now_s / PERIOD_S).round() as u64).is_multiple_of(20) {
        let state = ehs_protocol::NodeState::Running;
        rig.node
            .send_heartbeat(state, ehs_protocol::FaultCode::NONE)
            .expect("fits");
    }
    let before = allocations();
    rig.core.cycle(Timing {
        now_s: rig.now_s,
        ..Timing::default()
    });
    rig.core.estop_check(rig.now_s + 0.5 * PERIOD_S);
    let used = allocations() - before;
    rig.node_receive();
    rig.plant.advance(rig.current_a, 0.0, PERIOD_S);
    rig.now_s += PERIOD_S;
    used
}

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![0u8; 8]);
    assert!(allocations() > before);
    drop(v);
}

#[test]
fn a_period_allocates_nothing_in_any_state() {
    let mut rig = Rig::new(0.1);
    rig.arm_and_start();
    let mut total = 0;
    for _ in 0..2000 {
        total += counted_period(&mut rig);
    }
    assert_eq!(rig.core.state(), ehs_safety::State::Running);
    let before = allocations();
    rig.core.command(Command::Stop, rig.now_s).expect("stop");
    total += allocations() - before;
    for _ in 0..100 {
        total += counted_period(&mut rig);
    }
    rig.core.command(Command::EStop, rig.now_s).expect("estop");
    for _ in 0..100 {
        total += counted_period(&mut rig);
    }
    assert_eq!(total, 0, "the control period allocated {total} times");
}
