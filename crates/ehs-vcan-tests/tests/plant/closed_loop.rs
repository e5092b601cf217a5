//! The closed loop over vcan0: the stand-in SMC-SP controller in this
//! process against ehs-node tracks the sine as the offline simulation does.

use std::path::Path;
use std::time::Duration;

use ehs_config::Config;
use ehs_node::controller::LoopController;
use ehs_protocol::{FaultCode, NodeState};
use ehs_rt::PeriodicTimer;
use ehs_vcan_tests::cpus::{LOOP_CPU, NODE_CPU, on_cpu};
use ehs_vcan_tests::read_trace;

use crate::node::{PERIOD, Plant, controller_link, stats, tmp, wait_for_plant, write_config};

/// RMS and peak of (theta - reference) over t >= 1 s, deg.
fn rms_peak_deg(errors_rad: &[f64]) -> (f64, f64) {
    let n = errors_rad.len().max(1) as f64;
    let rms = (errors_rad.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let peak = errors_rad.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    (rms.to_degrees(), peak.to_degrees())
}

/// Closed-loop run length and the start-up time excluded from the error (as
/// in ehs-sim's metrics).
const LOOP_S: f64 = 5.0;
const SETTLE_S: f64 = 1.0;
/// Closed-loop attempts: one spoiled by a VM stall longer than the loop's
/// timeouts is repeated (see `closed_loop_over_vcan_tracks_the_sine...`).
const LOOP_ATTEMPTS: usize = 5;

/// The closed-loop case: the paper's 50 ms dead time (the plant reports
/// delayed values, the Smith predictor compensates), the sensor quantised as
/// the CAN frames carry it (so that the offline run sees the same
/// resolution), 1 kHz, and the sensor timeout and valve deadman at the
/// protocol's maximum of 15 periods, longer than most of the VM's stalls.
const LOOP_CONFIG: &str = "\
[plant]
dead_time_s = 0.05
angle_resolution_rad = 1e-4
pressure_resolution_pa = 1000.0

[bus.protocol]
rated_current_a = 0.010

[bus.protocol.timing]
sensor_timeout_us = 15000
valve_deadman_us = 15000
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

/// One closed-loop run over vcan0.
struct LoopRun {
    /// The longest wake-up delay of the controller and of the plant.
    stall: Duration,
    controller: NodeState,
    fault: FaultCode,
    /// Whether the plant latched its deadman while the controller ran (it
    /// does after the loop ends, before it is stopped).
    tripped: bool,
    /// RMS and peak error of the true plant angle over t >= 1 s, deg.
    rms_deg: f64,
    peak_deg: f64,
    samples: usize,
    summary: String,
}

/// Runs the stand-in controller against ehs-node for `LOOP_S`.
fn closed_loop(config_path: &Path, attempt: usize) -> LoopRun {
    let config = Config::load(config_path).unwrap_or_else(|e| panic!("{e}"));
    let cfg = config.protocol();
    let trace = tmp(&format!("loop-{attempt}-trace.csv"));
    let stats_path = tmp(&format!("loop-{attempt}-stats.json"));
    // The node and this loop on CPUs of their own (see `cpus`): on one,
    // under the VM's emulation, both fell tens of milliseconds behind.
    let plant = on_cpu(NODE_CPU, || {
        Plant::spawn(
            &format!("loop-{attempt}"),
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
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);

    let mut controller = LoopController::new(&config, &cfg).expect("valid");
    // ehsd's schedule: a cycle that ends late skips the deadlines it missed
    // (no burst of cycles to catch up, which no controller would run).
    let period_ns = u64::try_from(PERIOD.as_nanos()).expect("fits");
    let mut timer = PeriodicTimer::start(period_ns).expect("clock");
    let mut started_at = None;
    let mut previous: Option<Duration> = None;
    let (mut late_cycles, mut stall) = (0u64, Duration::ZERO);
    let mut end = Duration::ZERO;
    on_cpu(LOOP_CPU, || {
        for _ in 0..(LOOP_S * 1000.0) as u64 {
            let wake = timer.wait().expect("clock");
            let now = Duration::from_nanos(wake.woke_ns);
            // The gap since the previous cycle, beyond one period.
            let gap = previous.map_or(Duration::ZERO, |p| now.saturating_sub(p + PERIOD));
            previous = Some(now);
            late_cycles += u64::from(gap > PERIOD);
            stall = stall.max(gap);
            let cycle = controller.cycle(&mut link, now);
            if let Some(t_s) = cycle.t_s {
                started_at.get_or_insert(now - Duration::from_secs_f64(t_s));
            }
            end = now;
        }
    });
    plant.stop();
    let s = stats(&stats_path);
    let plant_late = Duration::from_micros(s["timing"]["max_late_us"].as_u64().expect("us"));

    // The true plant angle from the plant's trace, against the reference at
    // the same CLOCK_MONOTONIC time.
    let mut errors = Vec::new();
    let mut tripped = false;
    if let Some(started_at) = started_at {
        for row in read_trace(&trace).expect("trace") {
            let mono = Duration::from_nanos(row.at_ns);
            let theta = row.theta_rad;
            tripped |= mono <= end && row.fault;
            let Some(t) = mono.checked_sub(started_at) else {
                continue;
            };
            if t.as_secs_f64() >= SETTLE_S && mono <= end {
                let reference = controller.trajectory().sample(t.as_secs_f64()).pos_rad;
                errors.push(theta - reference);
            }
        }
    }
    let (rms_deg, peak_deg) = rms_peak_deg(&errors);
    let summary = format!(
        "attempt {attempt}: rms {rms_deg:.4} deg, peak {peak_deg:.4} deg over {} samples; \
         controller {:?} ({}), {} cycles more than 1 ms late, longest stall {:?}; plant \
         {} {}, {} late steps, max wake-up delay {plant_late:?}",
        errors.len(),
        controller.state(),
        controller.fault().name().unwrap_or("?"),
        late_cycles,
        stall,
        s["node"]["state"],
        s["node"]["fault"],
        s["timing"]["late_steps"],
    );
    LoopRun {
        stall: stall.max(plant_late),
        controller: controller.state(),
        fault: controller.fault(),
        tripped,
        rms_deg,
        peak_deg,
        samples: errors.len(),
        summary,
    }
}

/// Functional tracking over SocketCAN, not latency: the VM's loops wake up
/// 4-30 ms late several times per run (measured and printed), and during
/// such a stall the joint moves on with a stale command, by up to 2.2 rad/s
/// x 15 ms = 1.9 deg at the sine's peak speed. Measured in the VM: 0.07 to
/// 0.23 deg RMS, against 0.0026 deg offline (same case, same quantisation)
/// and 0.034 deg on the in-memory bus with the same 1 ms node step
/// (`ehs-node --bus memory --fast --step-us 1000`); one run in about ten,
/// with over a hundred late cycles and a 21 ms plant stall, reached 0.80 deg.
/// Tolerance: 1 deg RMS; without delay compensation the same case is at 10.6 deg
/// (docs/results.md) and a diverging loop trips. A stall longer than the
/// 15 ms timeouts stops the loop as it must (deadman or sensor timeout), or,
/// when the whole VM stalled (the node too, so no trip), is outside what the
/// loop is specified for. Such an attempt is repeated, and fails the test if
/// all are spoiled. A stop or a tracking error without such a stall fails
/// at once; an attempt that passes despite a stall counts. The loop keeps
/// ehsd's schedule (missed deadlines are skipped): with a catch-up ticker,
/// which ran its missed cycles back to back, one CI run fell 208 ms behind
/// over many late cycles and reached 55 deg RMS.
#[test]
fn closed_loop_over_vcan_tracks_the_sine_like_the_offline_simulation() {
    const TOLERANCE_DEG: f64 = 1.0;
    let config_path = write_config("loop.toml", LOOP_CONFIG);
    let config = Config::load(&config_path).unwrap_or_else(|e| panic!("{e}"));
    let timeout = Duration::from_micros(u64::from(config.protocol().timing.valve_deadman_us));
    let offline = offline_rms_deg(&config);
    let mut summaries = Vec::new();
    for attempt in 1..=LOOP_ATTEMPTS {
        let run = closed_loop(&config_path, attempt);
        summaries.push(run.summary.clone());
        let failed = run.controller != NodeState::Running
            || run.tripped
            || run.rms_deg.is_nan()
            || run.rms_deg > TOLERANCE_DEG;
        if failed && run.stall + PERIOD * 2 >= timeout {
            continue; // spoiled by the VM: try again
        }
        println!(
            "closed loop over vcan0 (offline {offline:.4} deg):\n{}",
            summaries.join("\n")
        );
        assert_eq!(
            run.controller,
            NodeState::Running,
            "stopped: {:?}",
            run.fault.name()
        );
        assert!(!run.tripped, "the plant's deadman tripped during the loop");
        assert!(run.samples >= 3600, "{} samples", run.samples);
        assert!(run.peak_deg.is_finite());
        assert!(
            run.rms_deg <= TOLERANCE_DEG,
            "rms {:.4} deg > {TOLERANCE_DEG} deg (offline {offline:.4} deg)",
            run.rms_deg
        );
        return;
    }
    panic!(
        "every attempt was spoiled by a VM stall longer than the {timeout:?} timeouts:\n{}",
        summaries.join("\n")
    );
}
