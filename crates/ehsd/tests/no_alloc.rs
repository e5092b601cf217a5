//! A counting global allocator proves that the control core's period allocates nothing
//! after start-up (running, stopping, faulting, e-stop checks), and that the control
//! thread's whole loop (`ehsd::rt::run`: timer, rings, updates, the simulated joint)
//! neither allocates nor frees: old data goes back to another thread.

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

/// Sends `update` and waits until the loop hands back what it replaced.
fn exchange(lp: &mut rig::live::Loop, update: ehsd::rt::Update) -> ehsd::rt::Update {
    lp.updates.push(update).expect("update ring");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    loop {
        if let Ok(old) = lp.retired.pop() {
            return old;
        }
        assert!(std::time::Instant::now() < deadline, "no update came back");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

#[test]
fn the_control_thread_allocates_and_frees_nothing_after_start_up() {
    use ehsd::rt::{SafetyUpdate, Update};
    use ehsd::telemetry::StateCode;
    use std::sync::atomic::Ordering;

    // Counted on the control thread itself, over the whole of `rt::run`: arm, run, a
    // retune, stop, a new trajectory, new limits, e-stop (flag), reset, the mid-period
    // checks and every telemetry push.
    let mut lp = rig::live::Loop::start();
    lp.drive();
    let mut gains = ehs_control::ControllerParams::default();
    gains.smc.lambda1 *= 1.1;
    assert!(matches!(
        exchange(&mut lp, Update::Retune(Box::new(gains))),
        Update::Retune(_)
    ));
    std::thread::sleep(std::time::Duration::from_millis(200));
    lp.command(Command::Stop);
    lp.wait_for(StateCode::Disabled);
    let sine: std::sync::Arc<dyn ehs_trajectory::Trajectory> =
        std::sync::Arc::new(ehs_trajectory::Sine::new(0.0, 1f64.to_radians(), 0.5).expect("sine"));
    let old = exchange(
        &mut lp,
        Update::Trajectory(ehsd::core::SharedTrajectory(sine)),
    );
    assert!(matches!(old, Update::Trajectory(_)));
    let back = exchange(
        &mut lp,
        Update::Safety(Box::new(SafetyUpdate {
            limits: ehs_safety::LimitsParams::default().si(),
            safety: ehs_safety::SafetyParams {
                arm_valid_frames: 7,
                ..ehs_safety::SafetyParams::default()
            },
            applied: false,
        })),
    );
    assert!(matches!(back, Update::Safety(ref u) if u.applied));
    lp.drive();
    lp.shared.estop.store(true, Ordering::Release);
    lp.wait_for(StateCode::EStopped);
    lp.reset();
    // What came back is freed here, on the test thread.
    drop((old, back));
    let counts = lp.finish();
    assert_eq!(
        (counts.allocations, counts.deallocations),
        (0, 0),
        "the control thread allocated {} and freed {} times after start-up",
        counts.allocations,
        counts.deallocations
    );
}
