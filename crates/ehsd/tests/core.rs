//! The control core against a simulated joint on a memory bus, period by period.

mod rig;

use ehs_safety::{FaultKind, LimitsParams, SafetyParams, State};
use ehsd::core::Command;
use ehsd::telemetry::StateCode;
use rig::Rig;

#[test]
fn arms_after_a_hundred_valid_frames_then_tracks_the_sine_through_the_dead_time() {
    let mut rig = Rig::new(0.1);
    rig.run(10);
    assert_eq!(rig.core.state(), State::Disabled);
    rig.core.command(Command::Arm, rig.now_s).unwrap();
    rig.run(99);
    assert!(
        matches!(rig.core.state(), State::Arming { .. }),
        "{:?}",
        rig.core.state()
    );
    rig.run(2);
    assert_eq!(rig.core.state(), State::Armed);
    assert_eq!(rig.current_a, 0.0, "armed is de-energised");
    rig.core.command(Command::Start, rig.now_s).unwrap();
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
    let e = rig.core.command(Command::Start, rig.now_s).unwrap_err();
    assert!(e.to_string().contains("arm first"), "{e}");
}

#[test]
fn sensor_silence_is_a_category_0_stop_within_the_timeout() {
    let mut rig = Rig::new(0.05);
    rig.arm_and_start();
    rig.run(500);
    assert!(rig.current_a.abs() > 0.0);
    rig.silent = true;
    let mut periods = 0;
    while rig.core.state() == State::Running {
        rig.step();
        periods += 1;
        assert!(periods < 10, "no stop after {periods} silent periods");
    }
    // Timeout 3 ms: detected in the 4th silent period at the latest, and the command of
    // that same period is already zero.
    assert!(periods <= 4, "{periods} periods");
    assert_eq!(rig.records.last().unwrap().current_a, 0.0);
    assert_eq!(rig.current_a, 0.0);
    match rig.core.state() {
        State::Faulted(f) => assert_eq!(f.kind, FaultKind::SensorTimeout),
        s => panic!("{s:?}"),
    }
    // Latched: frames coming back do not re-energise.
    rig.silent = false;
    rig.run(200);
    assert_eq!(rig.current_a, 0.0);
    assert!(matches!(rig.core.state(), State::Faulted(_)));
}

#[test]
fn reset_never_re_energises_and_restart_needs_arm_and_start() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(300);
    rig.core.command(Command::EStop, rig.now_s).unwrap();
    rig.step();
    assert_eq!(rig.current_a, 0.0);
    assert_eq!(rig.records.last().unwrap().state, StateCode::EStopped);
    rig.core.command(Command::Reset, rig.now_s).unwrap();
    rig.run(300);
    assert_eq!(rig.core.state(), State::Disabled);
    assert!(
        rig.records[rig.records.len() - 300..]
            .iter()
            .all(|r| r.current_a == 0.0)
    );
    assert!(rig.core.command(Command::Start, rig.now_s).is_err());
    rig.arm_and_start();
    rig.run(50);
    assert_eq!(rig.core.state(), State::Running);
}

#[test]
fn restart_begins_at_the_measured_position() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(700);
    rig.core.command(Command::Stop, rig.now_s).unwrap();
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
fn implausible_angle_is_a_category_0_stop_in_the_same_period() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(200);
    rig.next_sensor = Some(ehs_protocol::SensorFrame {
        status: Default::default(),
        angle_rad: None,
        p1_pa: Some(5e6),
        p2_pa: Some(5e6),
    });
    let r = rig.step();
    assert_eq!(r.current_a, 0.0);
    assert_eq!(r.fault_code, FaultKind::SensorImplausible.code());
}

fn run_until_state(rig: &mut Rig, want: StateCode, max: usize) -> bool {
    (0..max).any(|_| rig.step().state == want)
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
fn a_hard_limit_crossing_ramps_the_current_down_then_latches() {
    // A hard limit 1 deg beyond the soft one: the stop at the soft limit overshoots it.
    let limits = LimitsParams {
        angle_soft_max_deg: 25.0,
        angle_hard_max_deg: 26.0,
        ..LimitsParams::default()
    };
    let safety = SafetyParams {
        tracking_error_max_deg: 90.0,
        ..SafetyParams::default()
    };
    let mut rig = Rig::with(0.0, safety, limits);
    rig.arm_and_start();
    assert!(run_until_state(&mut rig, StateCode::Stopping, 3000));
    let ramp_start = rig.records.len();
    assert!(run_until_state(&mut rig, StateCode::Faulted, 100));
    let ramp = &rig.records[ramp_start - 1..rig.records.len() - 1];
    // Category 1: the current ramps to zero over the 20 ms ramp, then the fault latches.
    assert!(
        ramp.len() >= 15 && ramp.len() <= 21,
        "ramp of {} periods",
        ramp.len()
    );
    assert!(
        ramp.windows(2)
            .all(|w| w[1].current_a.abs() <= w[0].current_a.abs() + 1e-12)
    );
    assert_eq!(rig.records.last().unwrap().current_a, 0.0);
    match rig.core.state() {
        State::Faulted(f) => assert_eq!(f.kind, FaultKind::AngleLimit),
        s => panic!("{s:?}"),
    }
}

#[test]
fn an_engaged_estop_frame_on_the_bus_stops_the_valve() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(100);
    rig.node
        .send_estop(ehs_protocol::EStopCause::ButtonPressed, true)
        .unwrap();
    assert!(rig.core.estop_check(rig.now_s));
    rig.node_receive();
    assert_eq!(rig.current_a, 0.0);
    assert!(matches!(rig.core.state(), State::EStopped(f) if f.kind == FaultKind::EStopBus));
}

#[test]
fn an_operator_estop_flag_is_acted_on_mid_period() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(100);
    assert!(rig.current_a != 0.0);
    rig.estop.store(true, std::sync::atomic::Ordering::Release);
    assert!(rig.core.estop_check(rig.now_s));
    rig.node_receive();
    assert_eq!(rig.current_a, 0.0);
}

#[test]
fn consecutive_overruns_are_a_category_0_stop() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(100);
    rig.overruns = 2;
    let r = rig.step();
    assert_eq!(r.current_a, 0.0);
    assert_eq!(r.fault_code, FaultKind::Overrun.code());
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
    rig.core.command(Command::EStop, rig.now_s).unwrap();
    rig.step();
    let engaged = |rig: &Rig| {
        rig.node
            .estop(EStopSource::Controller)
            .map(|e| e.value.engaged)
    };
    assert_eq!(engaged(&rig), Some(true));
    rig.core.command(Command::Reset, rig.now_s).unwrap();
    rig.node_receive();
    assert_eq!(
        engaged(&rig),
        Some(false),
        "reset releases the e-stop request"
    );

    // A joint that still reports its e-stop latch keeps the core arming.
    rig.joint_state = NodeState::EStop;
    rig.core.command(Command::Arm, rig.now_s).unwrap();
    rig.run(300);
    assert_eq!(rig.records.last().unwrap().state, StateCode::Arming);
    rig.joint_state = NodeState::Arming;
    rig.run(130);
    assert_eq!(rig.core.state(), State::Armed);
}

/// How a fault source is provoked on a running rig.
type Provoke = fn(&mut Rig);

/// Runs `provoke` on a running joint and checks the reaction in the period that finds
/// the fault: category 0 commands zero current at once; category 1 starts the ramp at
/// once (never more current than the period before) and reaches zero within `ramp_s`.
fn check_reaction(name: &str, kind: FaultKind, safety: SafetyParams, provoke: Provoke) {
    let ramp_periods = (safety.ramp_s / rig::PERIOD_S).ceil() as usize;
    let mut rig = Rig::with(0.0, safety, LimitsParams::default());
    rig.arm_and_start();
    rig.run(300);
    assert_eq!(rig.core.state(), State::Running, "{name}: not running");
    provoke(&mut rig);
    let mut before = *rig.records.last().unwrap();
    for _ in 0..500 {
        let r = rig.step();
        let reacted = r.state != StateCode::Running;
        if !reacted {
            before = r;
            continue;
        }
        match kind.category() {
            ehs_safety::StopCategory::Cat0 => {
                assert_eq!(r.current_a, 0.0, "{name}: current in the detecting period");
                assert_eq!(r.fault_code, kind.code(), "{name}: {r:?}");
            }
            ehs_safety::StopCategory::Cat1 => {
                assert_eq!(r.state, StateCode::Stopping, "{name}: {r:?}");
                assert!(
                    r.current_a.abs() <= before.current_a.abs() + 1e-12,
                    "{name}: the ramp starts from the last current"
                );
                rig.run(ramp_periods + 1);
                let last = rig.records.last().unwrap();
                assert_eq!(last.current_a, 0.0, "{name}: zero after the ramp");
                assert_eq!(last.fault_code, kind.code(), "{name}: {last:?}");
            }
        }
        return;
    }
    panic!("{name}: no reaction in 500 periods");
}

#[test]
fn every_fault_source_takes_effect_in_the_period_that_finds_it() {
    let d = SafetyParams::default;
    let cases: [(&str, FaultKind, SafetyParams, Provoke); 7] = [
        ("bus-off", FaultKind::BusOff, d(), |r| {
            r.bus_state.set(ehs_can::BusState::BusOff)
        }),
        ("error-passive", FaultKind::BusErrorPassive, d(), |r| {
            r.bus_state.set(ehs_can::BusState::ErrorPassive)
        }),
        ("joint fault bit", FaultKind::JointFault, d(), |r| {
            r.next_sensor = Some(ehs_protocol::SensorFrame {
                status: ehs_protocol::SensorStatus {
                    valve_fault: true,
                    ..Default::default()
                },
                angle_rad: Some(r.plant.state().theta_rad),
                p1_pa: None,
                p2_pa: None,
            })
        }),
        (
            "joint heartbeat lost",
            FaultKind::JointHeartbeatLost,
            d(),
            |r| r.heartbeats = false,
        ),
        ("joint reports e-stop", FaultKind::JointFault, d(), |r| {
            r.joint_state = ehs_protocol::NodeState::EStop
        }),
        (
            "tracking error",
            FaultKind::TrackingError,
            SafetyParams {
                tracking_error_max_deg: 10.0,
                angle_step_max_deg: 90.0,
                divergence_max_deg: 90.0,
                ..d()
            },
            |r| {
                // The joint is pushed off the reference by an outside torque.
                let mut s = r.plant.state();
                s.theta_rad += 15f64.to_radians();
                r.plant.set_state(s);
            },
        ),
        (
            "predictor divergence",
            FaultKind::PredictorDivergence,
            SafetyParams {
                divergence_max_deg: 5.0,
                tracking_error_max_deg: 90.0,
                angle_step_max_deg: 90.0,
                ..d()
            },
            |r| {
                let mut s = r.plant.state();
                s.theta_rad -= 8f64.to_radians();
                r.plant.set_state(s);
            },
        ),
    ];
    for (name, kind, safety, provoke) in cases {
        check_reaction(name, kind, safety, provoke);
    }
}

#[test]
fn a_command_gone_stale_before_it_is_sent_is_replaced_by_zero_and_a_deadline_fault() {
    let mut rig = Rig::new(0.0);
    rig.arm_and_start();
    rig.run(300);
    assert!(rig.current_a != 0.0);
    // As when the process is stopped (SIGSTOP) between computing and sending.
    rig.on_time = false;
    let r = rig.step();
    assert_eq!(r.current_a, 0.0);
    assert_eq!(rig.current_a, 0.0, "the node got zero");
    assert_eq!(r.fault_code, FaultKind::Overrun.code());
    rig.on_time = true;
    rig.run(100);
    assert!(
        rig.records
            .iter()
            .rev()
            .take(100)
            .all(|r| r.current_a == 0.0)
    );
}
