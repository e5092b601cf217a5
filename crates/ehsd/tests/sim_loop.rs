//! The real control loop (`ehs_loop::rt::run`) on the simulated joint behind its bus, on
//! simulated time (`rig::stepped`): the loop sees exactly the configured dead time, the
//! joint's true angle reaches the telemetry, and the sim backend's lock-step holds
//! through a stall of the machine, which the deadline monitor still counts.

mod rig;

use ehs_loop::telemetry::{CycleRecord, StateCode};
use rig::setup::{PERIOD_NS, PERIOD_S};
use rig::stepped::{Action, Outcome, Stepped};

const MS: u64 = 1_000_000;
/// The rig's plant dead time in periods (0.1 s).
const DEAD_PERIODS: usize = 100;

/// Runs the joint from 10 ms, with `stall` on the wall clock, until `end_ns`.
fn running(mut s: Stepped, stall: Option<(u64, u64)>, end_ns: u64) -> Outcome {
    s.arm_and_start_at(10 * MS).at(end_ns, Action::Stop);
    if let Some((at_ns, ns)) = stall {
        s.at(at_ns, Action::Stall(ns));
    }
    s.run()
}

fn running_records(o: &Outcome) -> Vec<CycleRecord> {
    o.records
        .iter()
        .filter(|r| r.state == StateCode::Running)
        .copied()
        .collect()
}

#[test]
fn the_loop_sees_the_true_angle_exactly_one_dead_time_later() {
    let run = running(Stepped::new(), None, 1500 * MS);
    let records = running_records(&run);
    assert!(records.len() > 1000);
    assert!(records.iter().all(|r| r.theta_true_rad.is_finite()));
    // The measured angle of period k + d is the true angle of period k, quantised to
    // the sensor frame's 1e-4 rad, for d = the dead time and for no other delay.
    let mismatch = |d: usize| {
        let e: Vec<f64> = records
            .windows(d + 1)
            .map(|w| w[d].theta_meas_rad - w[0].theta_true_rad)
            .collect();
        let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
        (rms, e.iter().fold(0.0f64, |m, x| m.max(x.abs())))
    };
    let (rms, max) = mismatch(DEAD_PERIODS);
    assert!(
        max <= 0.5e-4 + 1e-9,
        "off by up to {max} rad at the dead time"
    );
    for d in [DEAD_PERIODS - 1, DEAD_PERIODS + 1] {
        assert!(mismatch(d).0 > 2.0 * rms, "delay {d} periods fits as well");
    }
}

#[test]
fn a_stall_of_the_machine_pauses_joint_and_controller_together_and_is_counted() {
    // As the daemon's sim backend runs: the wall clock apart from simulated time.
    let run = running(Stepped::lock_step(), Some((300 * MS, 20 * MS)), 600 * MS);
    // The deadline monitor saw the stall on the wall clock...
    assert!(run.counters.overruns >= 1, "{:?}", run.counters);
    assert!(run.counters.missed_deadlines >= 19, "{:?}", run.counters);
    assert!(run.records.iter().any(|r| r.overruns > 0));
    // ...but the control time moved one period per cycle throughout, and the joint ran
    // on through it (a 20 ms gap would otherwise trip the 3 ms sensor timeout and the
    // node's deadman).
    for (k, r) in run.records.iter().enumerate() {
        let t_s = (k + 1) as f64 * PERIOD_S;
        assert!((r.t_s - t_s).abs() < 1e-9, "record {k} at {} s", r.t_s);
    }
    let last = run.records.last().expect("records");
    assert_eq!(last.state, StateCode::Running, "{last:?}");
    assert!(run.commands.windows(2).all(|w| w[1].t_ns > w[0].t_ns));
    // The record (and so `ehsctl status`) carries the total, as the summary counts it;
    // the run of missed deadlines is over by the end.
    assert_eq!(last.overruns, run.counters.overruns, "{last:?}");
    assert_eq!(last.consecutive_missed, 0, "{last:?}");
}

#[test]
fn the_same_stall_on_a_clock_that_runs_by_itself_is_a_fault() {
    // Control time from the wall clock, as on a real bus: 20 ms without commands.
    let run = running(Stepped::new(), Some((300 * MS, 20 * MS)), 600 * MS);
    let last = run.records.last().expect("records");
    assert_eq!(last.state, StateCode::Faulted, "{last:?}");
    assert!(last.t_s > 0.3 && last.current_a == 0.0);
    let gap = run
        .records
        .windows(2)
        .map(|w| w[1].t_s - w[0].t_s)
        .fold(0.0, f64::max);
    assert!(
        gap >= 0.02,
        "the control time jumped by the stall ({gap} s)"
    );
    assert!(
        run.commands
            .last()
            .is_some_and(|c| c.t_ns > 300 * MS + PERIOD_NS)
    );
}
