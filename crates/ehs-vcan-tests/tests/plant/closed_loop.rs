//! The closed loop over vcan0: ehsd's own control loop in this process against
//! ehs-node tracks the sine as the offline simulation does.

use std::time::Duration;

use ehs_config::Config;
use ehs_loop::session::Ending;
use ehs_trajectory::Trajectory as _;
use ehs_vcan_tests::cpus::{NODE_CPU, on_cpu};
use ehs_vcan_tests::read_trace;

use crate::controller::run_loop;
use crate::node::{Plant, controller_link, stats, tmp, wait_for_plant, write_config};

/// RMS and peak of (theta - reference) over t >= 1 s, deg.
fn rms_peak_deg(errors_rad: &[f64]) -> (f64, f64) {
    let n = errors_rad.len().max(1) as f64;
    let rms = (errors_rad.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let peak = errors_rad.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    (rms.to_degrees(), peak.to_degrees())
}

/// Closed-loop run length (arming included) and the time after the start excluded
/// from the error (as in ehs-sim's metrics), s.
const LOOP_S: f64 = 5.0;
const SETTLE_S: f64 = 1.0;

/// The closed-loop case: the paper's 50 ms dead time (the plant reports
/// delayed values, the Smith predictor compensates), the sensor quantised as
/// the CAN frames carry it (so that the offline run sees the same
/// resolution), 1 kHz, and the sensor timeout and valve deadman at the
/// protocol's maximum of 15 periods, longer than most of the VM's stalls; the
/// loop's deadline fault after as many missed periods. Without the online
/// adaptation (the paper's fixed model, offline too): a node process the VM
/// stalls holds a stale current for up to 16 ms, which the estimator rightly
/// takes for a valve of another flow gain (E204, flow gain 2.05, in the first
/// VM run of this loop); identification and that trip are tested on simulated
/// time (`crates/ehsd/tests/plant_mismatch.rs`).
const LOOP_CONFIG: &str = "\
[controller.adaptation]
enabled = false

[plant]
dead_time_s = 0.05
angle_resolution_rad = 1e-4
pressure_resolution_pa = 1000.0

[bus.protocol]
rated_current_a = 0.010

[bus.protocol.timing]
sensor_timeout_us = 15000
valve_deadman_us = 15000

[realtime]
max_consecutive_overruns = 15
";

/// The offline figure for `config`: ehs-sim's closed loop (no bus, no
/// transport delay), RMS error over t >= 1 s, deg.
fn offline_rms_deg(config: &Config) -> f64 {
    let trajectory = config
        .reference
        .trajectory
        .build(&config.reference)
        .expect("valid");
    let case = ehs_sim::closed_loop::Case {
        plant: config.plant.clone(),
        nominal: config.plant.clone(),
        controller: config.controller.clone(),
        trajectory: trajectory.as_ref(),
        duration_s: LOOP_S,
        noise: ehs_sim::noise::NoiseSpec::default(),
        disturbance: &ehs_sim::disturbance::Disturbance::default(),
        drift: ehs_sim::closed_loop::DeadTimeDrift::default(),
    };
    let mut errors = Vec::new();
    let outcome = ehs_sim::closed_loop::run(&case, |s| {
        if s.t_s >= SETTLE_S {
            errors.push(s.theta_true_rad - s.ref_rad);
        }
    });
    assert_eq!(outcome, ehs_sim::closed_loop::Outcome::Completed);
    rms_peak_deg(&errors).0
}

/// Functional tracking over SocketCAN, not latency: the VM's loops wake up
/// 4-30 ms late several times per run (measured and printed), and during
/// such a stall the joint moves on with a stale command, by up to 2.2 rad/s
/// x 15 ms = 1.9 deg at the sine's peak speed. Measured in the VM with the
/// stand-in controller this loop replaced: 0.07 to 0.23 deg RMS, against
/// 0.0026 deg offline (same case, same quantisation); one run in about ten, with
/// over a hundred late cycles and a 21 ms plant stall, reached 0.80 deg.
/// Tolerance: 1 deg RMS; without delay compensation the same case is at 10.6 deg
/// (docs/results.md) and a diverging loop trips. The loop is ehsd's: a stall
/// longer than the 15 ms timeouts stops it as it must (sensor timeout, deadline
/// fault, or the node's deadman), and the test fails with the stall in its
/// report: it is not repeated. Its schedule skips missed deadlines (with a
/// catch-up ticker, which ran its missed cycles back to back, one CI run fell
/// 208 ms behind over many late cycles and reached 55 deg RMS).
#[test]
fn closed_loop_over_vcan_tracks_the_sine_like_the_offline_simulation() {
    const TOLERANCE_DEG: f64 = 1.0;
    let config_path = write_config("loop.toml", LOOP_CONFIG);
    let config = Config::load(&config_path).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        config.reference.blend_s <= SETTLE_S,
        "the errors are taken after the blend"
    );
    let offline = offline_rms_deg(&config);
    let trace = tmp("loop-trace.csv");
    let stats_path = tmp("loop-stats.json");
    // The node and the loop on CPUs of their own (see `cpus`): on one,
    // under the VM's emulation, both fell tens of milliseconds behind.
    let plant = on_cpu(NODE_CPU, || {
        Plant::spawn(
            "loop",
            &[
                "--config",
                config_path.to_str().expect("utf-8"),
                "--trace",
                trace.to_str().expect("utf-8"),
                "--stats",
                stats_path.to_str().expect("utf-8"),
            ],
        )
    });
    let mut link = controller_link(&config.protocol());
    wait_for_plant(&mut link);
    let run = run_loop(&config, link, LOOP_S);
    plant.stop();
    let s = stats(&stats_path);

    // The true angle from the node's trace (its own CLOCK_MONOTONIC), against the
    // reference at the same time on the loop's clock: from the start (the first
    // period running) to the loop's last period.
    let at_ns = |t_s: f64| run.t0_ns + (t_s * 1e9).round() as u64;
    let start_ns = run.outcome.started_s.map(at_ns);
    let end_ns = at_ns(run.records.last().expect("records").t_s);
    let mut errors = Vec::new();
    let mut tripped = false;
    for row in read_trace(&trace).expect("trace") {
        let (Some(start_ns), true) = (start_ns, row.at_ns <= end_ns) else {
            continue;
        };
        tripped |= row.fault;
        let Some(t_ns) = row.at_ns.checked_sub(start_ns) else {
            continue;
        };
        let t_s = Duration::from_nanos(t_ns).as_secs_f64();
        if t_s >= SETTLE_S {
            errors.push(row.theta_rad - run.trajectory.sample(t_s).pos_rad);
        }
    }
    let (rms_deg, peak_deg) = rms_peak_deg(&errors);
    let c = run.outcome.exit.counters;
    let gap_s = run
        .records
        .windows(2)
        .map(|w| w[1].t_s - w[0].t_s)
        .fold(0.0, f64::max);
    println!(
        "closed loop over vcan0 (offline {offline:.4} deg): rms {rms_deg:.4} deg, peak \
         {peak_deg:.4} deg over {} samples; loop {:?}, {} overruns ({} deadlines \
         missed), longest gap between periods {:.1} ms; node {} {}, {} missed steps, max \
         wake-up delay {} us",
        errors.len(),
        run.outcome.ending,
        c.overruns,
        c.missed_deadlines,
        gap_s * 1e3,
        s["node"]["state"],
        s["node"]["fault"],
        s["node"]["missed_steps"],
        s["timing"]["max_late_us"],
    );
    assert_eq!(run.outcome.ending, Ending::Completed, "the loop stopped");
    assert!(!tripped, "the node latched a fault during the loop");
    assert!(errors.len() >= 3600, "{} samples", errors.len());
    assert!(peak_deg.is_finite());
    assert!(
        rms_deg <= TOLERANCE_DEG,
        "rms {rms_deg:.4} deg > {TOLERANCE_DEG} deg (offline {offline:.4} deg)"
    );
}
