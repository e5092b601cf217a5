//! The control core against a simulated joint on a memory bus, period by period: every
//! fault source (sensor, bus, e-stop, deadline, limits) reacts in the period that finds
//! it, by its stop category.

mod rig;

use ehs_loop::telemetry::StateCode;
use ehs_safety::{FaultKind, LimitsParams, SafetyParams, State};
use rig::{Rig, run_until_state};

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
    assert!(rig.core.estop_check(rig.now));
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
    assert!(rig.core.estop_check(rig.now));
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
                angle_rad: Some(r.true_angle()),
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
            r.joint_state = Some(ehs_protocol::NodeState::EStop)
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
            // The joint is pushed off the reference by an outside torque.
            |r| r.push_joint(15f64.to_radians()),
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
            |r| r.push_joint(-8f64.to_radians()),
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
