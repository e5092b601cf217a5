//! ehsd's own control loop (`ehs_loop`: the control core under the real-time loop,
//! armed and started through its rings) closed around the simulated node on the
//! in-memory bus, on simulated time: what `ehs-node --bus memory --fast` runs.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ehs_config::Config;
use ehs_link::ControllerLink;
use ehs_loop::core::{Core, CoreConfig, SharedTrajectory};
use ehs_loop::rt::Clocks;
use ehs_loop::session::{self, Ending, Outcome};
use ehs_loop::telemetry::{CycleRecord, StateCode};
use ehs_node::faults::{BadAngle, BadAngleKind, FaultConfig};
use ehs_node::sim::{SimBus, SimJoint};
use ehs_rt::SimulatedClock;
use ehs_safety::FaultKind;

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

/// `config`'s core and its joint with `faults`, from the reference's start angle, for
/// `seconds` of simulated time; every period's record.
fn closed_loop(
    config: &Config,
    faults: FaultConfig,
    seconds: f64,
) -> (Outcome<SimBus>, Vec<CycleRecord>) {
    let trajectory = config
        .reference
        .trajectory
        .build_within(&config.reference, &config.path_limits())
        .expect("trajectory");
    let joint = SimJoint {
        initial_angle_rad: trajectory.sample(0.0).pos_rad,
        faults,
        ..SimJoint::new(&config.plant)
    };
    let proto = config.protocol();
    let clock = SimulatedClock::new(0);
    let bus =
        SimBus::new(&joint, &proto, config.controller.period_s, clock.clone()).expect("joint");
    let truth = bus.truth();
    let mut core = Core::new(
        ControllerLink::new(bus, &proto).expect("link"),
        CoreConfig::from_config(config),
        SharedTrajectory(Arc::from(trajectory)),
        config.realtime.max_consecutive_overruns,
        Arc::new(AtomicBool::new(false)),
    );
    core.set_truth(truth);
    let clocks = Clocks {
        wall: clock.clone(),
        control: clock,
    };
    let mut records = Vec::with_capacity((seconds * 1000.0) as usize + 1);
    let stop = AtomicBool::new(false);
    let outcome = session::run(core, clocks, &config.realtime, seconds, &stop, |r| {
        records.push(*r)
    })
    .expect("simulated time");
    (outcome, records)
}

/// RMS and peak of (true angle - reference) from 1 s after the start, deg.
fn tracking_deg(records: &[CycleRecord], started_s: f64) -> (f64, f64, usize) {
    let e: Vec<f64> = records
        .iter()
        .filter(|r| r.state == StateCode::Running && r.t_s >= started_s + 1.0)
        .map(|r| r.theta_true_rad - r.ref_rad)
        .collect();
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt();
    let peak = e.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    (rms.to_degrees(), peak.to_degrees(), e.len())
}

/// The record that ended the run by a trip.
fn trip(outcome: &Outcome<SimBus>) -> CycleRecord {
    match outcome.ending {
        Ending::Tripped(r) => r,
        ref other => panic!("no trip: {other:?}"),
    }
}

#[test]
fn the_daemons_loop_tracks_the_sine_through_the_node() {
    for dead_time_s in [0.0, 0.05] {
        let mut config = Config::default();
        config.plant.dead_time_s = dead_time_s;
        let (outcome, records) = closed_loop(&config, FaultConfig::default(), 4.0);
        assert_eq!(outcome.ending, Ending::Completed);
        assert_eq!(records.len(), 4000, "one record per period");
        let started_s = outcome.started_s.expect("started");
        // Armed after the default 100 valid frames.
        assert!(
            started_s > 0.1 && started_s < 0.12,
            "started at {started_s} s"
        );
        let (rms, peak, samples) = tracking_deg(&records, started_s);
        // 1e-4 rad angle and 1 kPa pressure quantisation, and the loop's one period
        // of transport with no dead time configured.
        assert!(
            rms < 0.03 && peak < 0.1,
            "dead time {dead_time_s}: rms {rms}, peak {peak}"
        );
        assert!(samples > 2800, "{samples} samples");
        let node = outcome.exit.joints.first().link().bus().node();
        assert_eq!(node.stats().deadman_trips, 0);
        assert!(!node.heartbeat_lost());
    }
}

#[test]
fn a_silent_node_trips_the_sensor_timeout() {
    let faults = FaultConfig {
        silent_after: Some(ms(500)),
        ..FaultConfig::default()
    };
    let (outcome, records) = closed_loop(&Config::default(), faults, 1.0);
    let r = trip(&outcome);
    assert_eq!(
        (r.state, r.fault_code),
        (StateCode::Faulted, FaultKind::SensorTimeout.code())
    );
    assert_eq!(r.current_a, 0.0, "zero in the period that finds it");
    // The node's time starts with the loop's first period; the last frame left at
    // 500 ms of it, and the 3 ms timeout is exceeded at the fourth period after.
    assert!((0.503..=0.506).contains(&r.t_s), "tripped at {} s", r.t_s);
    let before = records.iter().rfind(|x| x.t_s < r.t_s).expect("records");
    assert_eq!(before.state, StateCode::Running);
}

#[test]
fn an_invalid_or_out_of_range_angle_trips_at_once() {
    for (kind, fault) in [
        (BadAngleKind::Invalid, FaultKind::SensorImplausible),
        (BadAngleKind::OutOfRange, FaultKind::SensorImplausible),
    ] {
        let faults = FaultConfig {
            bad_angle: Some(BadAngle {
                kind,
                after: ms(300),
            }),
            ..FaultConfig::default()
        };
        let (outcome, _) = closed_loop(&Config::default(), faults, 1.0);
        let r = trip(&outcome);
        assert_eq!(r.fault_code, fault.code(), "{kind:?}: {r:?}");
        assert_eq!(r.current_a, 0.0);
        // The first bad frame leaves at 300 ms of node time and is read in the next
        // period.
        assert!((0.301..=0.303).contains(&r.t_s), "{kind:?} at {} s", r.t_s);
    }
}
