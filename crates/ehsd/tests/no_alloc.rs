//! A counting global allocator proves that the control core's period allocates nothing
//! after start-up (running, stopping, faulting, e-stop checks), and that the control
//! thread's whole loop (`ehs_loop::rt::run`: timer, clocks, rings, updates, the bus with the
//! simulated joint behind it) neither allocates nor frees, on the daemon's sim backend
//! and on a generic bus: old data goes back to another thread.

mod rig;

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ehs_alloc_count::allocations;
use ehs_loop::core::{Command, Timing};
use ehs_loop::rt::Update;
use ehs_loop::telemetry::StateCode;
use rig::live::{Loop, ThreadCounts};
use rig::{PERIOD, Rig};

#[global_allocator]
static GLOBAL: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

/// One period like `Rig::step`, counting only the core's own allocations.
fn counted_period(rig: &mut Rig) -> u64 {
    rig.before_cycle();
    let before = allocations();
    rig.core.cycle(Timing {
        now: rig.now,
        ..Timing::default()
    });
    rig.core.estop_check(rig.now + PERIOD / 2);
    let used = allocations() - before;
    rig.after_cycle();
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
    rig.core.command(Command::Stop, rig.now).expect("stop");
    total += allocations() - before;
    for _ in 0..100 {
        total += counted_period(&mut rig);
    }
    rig.core.command(Command::EStop, rig.now).expect("estop");
    for _ in 0..100 {
        total += counted_period(&mut rig);
    }
    assert_eq!(total, 0, "the control period allocated {total} times");
}

/// Drives the loop through everything its thread does after start-up: arm, run, a
/// retune, stop, a new trajectory, new limits, an e-stop through the operator's flag,
/// reset, and (where the bus can inject frames) an e-stop frame from the bus and a
/// reset; the mid-period checks and every telemetry push on the way. Returns what came
/// back from the loop, to be freed by the caller (off the control thread).
fn exercise(lp: &mut Loop, joints: usize, mut bus_estop: impl FnMut()) -> Vec<Update> {
    use ehs_loop::rt::{JointUpdate, SafetySettings};

    let mut back = Vec::new();
    lp.drive();
    let mut gains = ehs_control::ControllerParams::default();
    gains.smc.lambda1 *= 1.1;
    let old = lp.exchange(Update {
        joints: (0..joints)
            .map(|_| JointUpdate {
                controller: Some(gains.clone()),
                ..JointUpdate::default()
            })
            .collect(),
        ..Update::default()
    });
    assert_eq!(old.outcome, Some(Ok(())));
    back.push(*old);
    run_periods(lp, 200);
    assert_eq!(lp.state(), StateCode::Running, "retuned");
    lp.command(Command::Stop);
    lp.wait_for(StateCode::Disabled);
    let sine: std::sync::Arc<dyn ehs_trajectory::Trajectory> =
        std::sync::Arc::new(ehs_trajectory::Sine::new(0.0, 1f64.to_radians(), 0.5).expect("sine"));
    // A whole reload at once: trajectory, limits and safety bounds, gains.
    let old = lp.exchange(Update {
        joints: (0..joints)
            .map(|_| JointUpdate {
                trajectory: Some((ehs_loop::core::SharedTrajectory(sine.clone()), 0.5)),
                safety: Some(SafetySettings {
                    limits: ehs_safety::LimitsParams::default().si(),
                    safety: ehs_safety::SafetyParams {
                        arm_valid_frames: 7,
                        ..ehs_safety::SafetyParams::default()
                    },
                }),
                controller: Some(ehs_control::ControllerParams::default()),
            })
            .collect(),
        ..Update::default()
    });
    assert_eq!(old.outcome, Some(Ok(())));
    back.push(*old);
    lp.drive();
    lp.shared.estop.store(true, Ordering::Release);
    lp.wait_for(StateCode::EStopped);
    lp.reset();
    lp.drive();
    bus_estop();
    lp.wait_for(StateCode::EStopped);
    lp.reset();
    back
}

/// Waits until the loop has run `periods` more periods by its own count (the heartbeat
/// it increments every period), however slow the machine is; at most 30 s.
fn run_periods(lp: &Loop, periods: u64) {
    let from = lp.shared.heartbeat.load(Ordering::Acquire);
    let deadline = Instant::now() + Duration::from_secs(30);
    while lp.shared.heartbeat.load(Ordering::Acquire) < from + periods {
        assert!(
            Instant::now() < deadline,
            "the loop did not run {periods} periods within 30 s (state {:?})",
            lp.state()
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn assert_nothing_allocated(counts: ThreadCounts) {
    assert_eq!(
        (counts.allocations, counts.deallocations),
        (0, 0),
        "the control thread allocated {} and freed {} times after start-up",
        counts.allocations,
        counts.deallocations
    );
}

#[test]
fn the_control_thread_of_the_sim_backend_allocates_and_frees_nothing_after_start_up() {
    // The daemon's own types: SimBus on its SimulatedClock, monotonic wall
    // clock. The bus path's e-stop comes from the flag here (the daemon's bus has no
    // injection); the generic bus below takes a frame.
    let mut lp = Loop::daemon_sim();
    let estop = lp.shared.estop.clone();
    let back = exercise(&mut lp, 1, || estop.store(true, Ordering::Release));
    let counts = lp.finish();
    drop(back);
    assert_nothing_allocated(counts);
}

#[test]
fn the_control_thread_of_four_simulated_joints_allocates_and_frees_nothing_after_start_up() {
    // Four joints in one loop: every phase, the one stop and the commands for all.
    let mut lp = Loop::daemon_sim_joints(4);
    let estop = lp.shared.estop.clone();
    let back = exercise(&mut lp, 4, || estop.store(true, Ordering::Release));
    let counts = lp.finish();
    drop(back);
    assert_nothing_allocated(counts);
}

#[test]
fn the_control_thread_on_a_generic_bus_allocates_and_frees_nothing_after_start_up() {
    let (mut lp, mut recorder) = Loop::recording(ehs_rt::MonotonicClock);
    let frame = estop_frame(&recorder.protocol);
    let back = exercise(&mut lp, 1, || recorder.inject.push(frame).expect("inject"));
    let counts = lp.finish();
    drop(back);
    assert_nothing_allocated(counts);
    // The bus logged what the loop sent, the e-stop command included.
    let stopped = recorder.events().iter().any(|e| {
        matches!(e, rig::live::Event::Sent(_, f)
            if recorder.command_mode(f) == Some((ehs_protocol::ValveMode::Disabled, 0.0)))
    });
    assert!(stopped);
}

fn estop_frame(protocol: &ehs_protocol::ProtocolConfig) -> ehs_can::Frame {
    use ehs_protocol::{EStop, EStopCause, EStopSource, Message};
    let engaged = EStop {
        source: EStopSource::ExternalButton,
        cause: EStopCause::ButtonPressed,
        engaged: true,
    };
    let encoded = ehs_protocol::encode(&Message::EStop(engaged), 0, protocol).expect("encode");
    ehs_can::Frame::from_array(encoded.id, encoded.data)
}
