//! The control core against a simulated joint on a memory bus, period by period: arming,
//! tracking through the dead time, start, reset and restart, the soft band, retuning.

mod rig;

use ehs_loop::core::Command;
use ehs_loop::telemetry::StateCode;
use ehs_safety::{LimitsParams, SafetyParams, State};
use rig::{Rig, run_until_state};

#[test]
fn arms_after_a_hundred_valid_frames_then_tracks_the_sine_through_the_dead_time() {
    let mut rig = Rig::new(0.1);
    rig.run(10);
    assert_eq!(rig.core.state(), State::Disabled);
    rig.core.command(Command::Arm, rig.now).unwrap();
    rig.run(99);
    assert!(
        matches!(rig.core.state(), State::Arming { .. }),
        "{:?}",
        rig.core.state()
    );
    rig.run(2);
    assert_eq!(rig.core.state(), State::Armed);
    assert_eq!(rig.current_a, 0.0, "armed is de-energised");
    rig.core.command(Command::Start, rig.now).unwrap();
    rig.run(5000);
    assert_eq!(rig.core.state(), State::Running);
    // RMS of (true angle - reference) over the last 3 s.
    let tail = &rig.records[rig.records.len() - 3000..];
    let rms = (tail
        .iter()
        .map(|r| (r.theta_used_rad - r.ref_rad).powi(2))
        .sum::<f64>()
        / tail.len() as f64)
        .sqrt()
        .to_degrees();
    assert!(rms < 0.05, "predicted-vs-reference rms {rms} deg");
    let divergence = tail
        .iter()
        .map(|r| r.divergence_rad.abs())
        .fold(0.0, f64::max);
    // Only the CAN quantisation (1e-4 rad, 1 kPa) separates model and plant.
    assert!(
        divergence < 1e-3,
        "exact model, yet the predictor diverges by {divergence} rad"
    );
    let err = (rig.true_angle() - rig.records.last().unwrap().ref_rad).to_degrees();
    assert!(err.abs() < 0.5, "true angle off by {err} deg");
}

#[test]
fn start_needs_armed_and_reports_why() {
    let mut rig = Rig::new(0.0);
    rig.run(5);
    let e = rig.core.command(Command::Start, rig.now).unwrap_err();
    assert!(e.to_string().contains("arm first"), "{e}");
}

#[test]
fn reset_never_re_energises_and_restart_needs_arm_and_start() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(300);
    rig.core.command(Command::EStop, rig.now).unwrap();
    rig.step();
    assert_eq!(rig.current_a, 0.0);
    assert_eq!(rig.records.last().unwrap().state, StateCode::EStopped);
    rig.core.command(Command::Reset, rig.now).unwrap();
    rig.run(300);
    assert_eq!(rig.core.state(), State::Disabled);
    assert!(
        rig.records[rig.records.len() - 300..]
            .iter()
            .all(|r| r.current_a == 0.0)
    );
    assert!(rig.core.command(Command::Start, rig.now).is_err());
    rig.arm_and_start();
    rig.run(50);
    assert_eq!(rig.core.state(), State::Running);
}

#[test]
fn restart_begins_at_the_measured_position() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(700);
    rig.core.command(Command::Stop, rig.now).unwrap();
    rig.run(100);
    assert_eq!(rig.core.state(), State::Disabled);
    let here = rig.true_angle();
    rig.arm_and_start();
    let first = rig.step();
    assert!(
        (first.ref_rad - here).abs() < 2e-3,
        "ref {} vs {here}",
        first.ref_rad
    );
}

#[test]
fn the_soft_limit_holds_position_under_control() {
    let limits = LimitsParams {
        angle_soft_max_deg: 25.0,
        angle_hard_max_deg: 35.0,
        ..LimitsParams::default()
    };
    let safety = SafetyParams {
        tracking_error_max_deg: 90.0,
        ..SafetyParams::default()
    };
    let mut rig = Rig::with(0.0, safety, limits);
    rig.arm_and_start();
    // The sine peaks at 30 deg, beyond the soft limit.
    assert!(run_until_state(&mut rig, StateCode::Holding, 3000));
    rig.run(1000);
    assert_eq!(rig.core.state(), State::Holding);
    let held = rig.true_angle().to_degrees();
    assert!((held - 25.0).abs() < 0.5, "held at {held} deg");
    assert!(rig.current_a.is_finite());
}

#[test]
fn a_gain_retuned_while_running_takes_effect_on_the_next_period() {
    let mut a = Rig::new(0.1);
    let mut b = Rig::new(0.1);
    a.arm_and_start();
    b.arm_and_start();
    a.run(1500);
    b.run(1500);
    let (la, lb) = (a.records.last().unwrap(), b.records.last().unwrap());
    assert_eq!(la.current_a, lb.current_a, "identical rigs");
    let mut params = ehs_control::ControllerParams::default();
    params.smc.lambda1 = 1600.0;
    params.smc.lambda2 = 80.0;
    b.core.retune(&params);
    let (ra, rb) = (a.step(), b.step());
    assert!(
        (ra.current_a - rb.current_a).abs() > 1e-9,
        "the retuned gain did not change the very next command: {} vs {}",
        ra.current_a,
        rb.current_a
    );
    b.run(2000);
    assert_eq!(b.core.state(), State::Running);
}

#[test]
fn reset_after_an_operator_estop_releases_it_for_the_node_and_arming_waits_for_the_joint() {
    use ehs_protocol::{EStopSource, NodeState};
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(50);
    rig.core.command(Command::EStop, rig.now).unwrap();
    rig.step();
    let engaged = |rig: &Rig| {
        rig.node
            .estop(EStopSource::Controller)
            .map(|e| e.value.engaged)
    };
    assert_eq!(engaged(&rig), Some(true));
    rig.core.command(Command::Reset, rig.now).unwrap();
    rig.node_receive();
    assert_eq!(
        engaged(&rig),
        Some(false),
        "reset releases the e-stop request"
    );

    // A joint that still reports its e-stop latch keeps the core arming.
    rig.joint_state = Some(NodeState::EStop);
    rig.core.command(Command::Arm, rig.now).unwrap();
    rig.run(300);
    assert_eq!(rig.records.last().unwrap().state, StateCode::Arming);
    rig.joint_state = Some(NodeState::Arming);
    rig.run(130);
    assert_eq!(rig.core.state(), State::Armed);
}
