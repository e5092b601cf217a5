//! The `ehs-plant` binary as the joint node on vcan0, against the SMC-SP
//! stand-in controller (and raw frames) in this test process.
//! Run with `cargo xtask vcan-test`.
//!
//! In the VM (software emulation on a shared 2-core host) timing is
//! functional, not a latency figure: a 1 kHz loop there wakes 0.2 ms late
//! at the median and 2-6 ms late at the 99th percentile, with stalls of
//! 10-40 ms (measured with this suite's loops). The tests therefore
//! - run the node with 1 ms steps (`NODE_STEP`; a 10 kHz loop cannot keep
//!   up under emulation);
//! - time the deadman on CLOCK_MONOTONIC of both processes (candump's
//!   kernel timestamps jitter by about 1 ms in the VM) and allow only the
//!   node's own reported lateness on top of the 3 ms;
//! - give the closed loop timeouts longer than most VM stalls, and repeat
//!   an attempt stopped by a longer one.
//!
//! Each test prints what it measured (libtest shows it when a test fails).

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use ehs_can::embedded_can::Frame as _;
use ehs_can::{CanBus, ExtendedId, Frame, SocketCanBus, StandardId};
use ehs_config::Config;
use ehs_link::{ControllerLink, controller_receive_ids, frame_view, to_can_frame};
use ehs_plant::clock::{Ticker, monotonic_now};
use ehs_plant::controller::LoopController;
use ehs_protocol::{
    FaultCode, Message, NodeState, ProtocolConfig, RawFrame, SensorFrame, SensorStatus, Stream,
    ValveCommand, ValveMode, decode, encode,
};
use ehs_vcan_tests::{VCAN0, VCAN1, all_frame_receivers, set_link_up, tool};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// The protocol's command and sensor period.
const PERIOD: Duration = Duration::from_millis(1);
/// The node's step in the VM (see the module documentation).
const NODE_STEP: Duration = Duration::from_millis(1);

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("ehs-vcan-plant-{name}"))
}

fn plant_bin() -> PathBuf {
    tool("EHS_PLANT_BIN", "ehs-plant")
}

/// The ehs-plant process on vcan0; killed on drop if still running.
struct Plant {
    child: Option<Child>,
}

impl Plant {
    fn spawn(args: &[&str]) -> Self {
        let bin = plant_bin();
        let step_us = NODE_STEP.as_micros().to_string();
        let child = Command::new(&bin)
            .args(["--iface", VCAN0, "--step-us", &step_us])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", bin.display()));
        Self { child: Some(child) }
    }

    /// Stops the plant with SIGTERM (it then writes its outputs); panics
    /// unless it exits successfully.
    fn stop(mut self) {
        let mut child = self.child.take().expect("running");
        signal(&child, Signal::SIGTERM);
        let status = wait(&mut child, Duration::from_secs(20), "ehs-plant");
        let (stdout, stderr) = outputs(&mut child);
        assert!(
            status.success(),
            "ehs-plant failed ({status}):\n{stdout}\n{stderr}"
        );
    }
}

impl Drop for Plant {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn signal(child: &Child, signal: Signal) {
    let pid = Pid::from_raw(i32::try_from(child.id()).expect("pid fits"));
    kill(pid, signal).unwrap_or_else(|e| panic!("cannot signal {pid}: {e}"));
}

fn wait(child: &mut Child, timeout: Duration, name: &str) -> ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{name} did not exit within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn outputs(child: &mut Child) -> (String, String) {
    let mut stdout = String::new();
    let mut stderr = String::new();
    if let Some(mut pipe) = child.stdout.take() {
        let _ = pipe.read_to_string(&mut stdout);
    }
    if let Some(mut pipe) = child.stderr.take() {
        let _ = pipe.read_to_string(&mut stderr);
    }
    (stdout, stderr)
}
/// `candump -L vcan0` writing to a file; stopped with SIGINT.
struct Candump {
    child: Option<Child>,
    path: PathBuf,
}

impl Candump {
    fn start(name: &str) -> Self {
        let path = tmp(name);
        let file = std::fs::File::create(&path).expect("candump log");
        let before = all_frame_receivers(VCAN0).expect("CAN proc files");
        let candump = tool("EHS_CANDUMP", "candump");
        let mut child = Command::new(&candump)
            .args(["-L", VCAN0])
            .stdout(Stdio::from(file))
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", candump.display()));
        let deadline = Instant::now() + Duration::from_secs(10);
        while all_frame_receivers(VCAN0).expect("CAN proc files") <= before {
            if let Ok(Some(status)) = child.try_wait() {
                panic!("candump exited early: {status}");
            }
            assert!(Instant::now() < deadline, "candump did not start listening");
            std::thread::sleep(Duration::from_millis(5));
        }
        Self {
            child: Some(child),
            path,
        }
    }

    /// Stops candump and returns `(seconds, frame)` per logged line.
    fn stop(mut self) -> Vec<(f64, Frame)> {
        let mut child = self.child.take().expect("running");
        signal(&child, Signal::SIGINT);
        wait(&mut child, Duration::from_secs(10), "candump");
        let text = std::fs::read_to_string(&self.path).expect("candump log");
        text.lines()
            .map(|line| {
                let fields: Vec<&str> = line.split_whitespace().collect();
                assert_eq!(fields.len(), 3, "unexpected candump line {line:?}");
                let stamp = fields[0].trim_matches(|c| c == '(' || c == ')');
                let seconds: f64 = stamp
                    .parse()
                    .unwrap_or_else(|_| panic!("stamp in {line:?}"));
                let frame = fields[2]
                    .parse()
                    .unwrap_or_else(|e| panic!("{line:?}: {e}"));
                (seconds, frame)
            })
            .collect()
    }
}

impl Drop for Candump {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn raw_id(frame: &Frame) -> Option<u16> {
    match frame.id() {
        ehs_can::Id::Standard(id) => Some(id.as_raw()),
        ehs_can::Id::Extended(_) => None,
    }
}

fn controller_link(cfg: &ProtocolConfig) -> ControllerLink<SocketCanBus> {
    let bus =
        SocketCanBus::open(VCAN0, &controller_receive_ids(cfg)).unwrap_or_else(|e| panic!("{e}"));
    ControllerLink::new(bus, cfg).expect("valid protocol config")
}

/// Polls until the plant's first sensor frame arrives.
fn wait_for_plant(link: &mut ControllerLink<SocketCanBus>) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while link.latest_sensor().is_none() {
        assert!(
            Instant::now() < deadline,
            "no sensor frame from ehs-plant within 10 s"
        );
        std::thread::sleep(Duration::from_millis(1));
        link.poll(monotonic_now().expect("clock"));
    }
}

fn stats(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("stats JSON")
}

fn write_config(name: &str, text: &str) -> PathBuf {
    let path = tmp(name);
    std::fs::write(&path, text).expect("config");
    path
}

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
const LOOP_ATTEMPTS: usize = 3;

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

/// Runs the stand-in controller against ehs-plant for `LOOP_S`.
fn closed_loop(config_path: &Path, attempt: usize) -> LoopRun {
    let config = Config::load(config_path).unwrap_or_else(|e| panic!("{e}"));
    let cfg = config.protocol();
    let trace = tmp(&format!("loop-{attempt}-trace.csv"));
    let stats_path = tmp(&format!("loop-{attempt}-stats.json"));
    let plant = Plant::spawn(&[
        "--config",
        config_path.to_str().expect("utf-8"),
        "--trace",
        trace.to_str().expect("utf-8"),
        "--stats",
        stats_path.to_str().expect("utf-8"),
    ]);
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);

    let mut controller = LoopController::new(&config, &cfg).expect("valid");
    let cycles = (LOOP_S * 1000.0) as u64;
    let mut started_at = None;
    let mut ticker = Ticker::realtime(PERIOD).expect("clock");
    let mut end = Duration::ZERO;
    for _ in 0..cycles {
        let now = ticker.tick().expect("clock");
        let cycle = controller.cycle(&mut link, now);
        if let Some(t_s) = cycle.t_s {
            started_at.get_or_insert(now - Duration::from_secs_f64(t_s));
        }
        end = now;
    }
    plant.stop();
    let s = stats(&stats_path);
    let plant_late = Duration::from_micros(s["timing"]["max_late_us"].as_u64().expect("us"));

    // The true plant angle from the plant's trace, against the reference at
    // the same CLOCK_MONOTONIC time.
    let mut errors = Vec::new();
    let mut tripped = false;
    if let Some(started_at) = started_at {
        let text = std::fs::read_to_string(&trace).expect("trace");
        for line in text.lines().skip(1) {
            let fields: Vec<&str> = line.split(',').collect();
            let mono = Duration::from_nanos(fields[0].parse().expect("mono_ns"));
            let theta: f64 = fields[1].parse().expect("theta_rad");
            tripped |= mono <= end && fields[6] == "Fault";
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
         controller {:?} ({}), {} cycles late by > 1 ms, max wake-up delay {:?}; plant \
         {} {}, {} late steps, max wake-up delay {plant_late:?}",
        errors.len(),
        controller.state(),
        controller.fault().name().unwrap_or("?"),
        ticker.late_ticks(),
        ticker.max_late(),
        s["node"]["state"],
        s["node"]["fault"],
        s["timing"]["late_steps"],
    );
    LoopRun {
        stall: ticker.max_late().max(plant_late),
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
/// (`ehs-plant --bus memory --fast --step-us 1000`); one run in about ten,
/// with over a hundred late cycles and a 21 ms plant stall, reached 0.80 deg.
/// Tolerance: 1 deg RMS; without delay compensation the same case is at 10.6 deg
/// (docs/results.md) and a diverging loop trips. A stall longer than the
/// 15 ms timeouts stops the loop as it must (deadman or sensor timeout):
/// such an attempt is repeated, and fails the test if all are spoiled. A
/// stop without such a stall fails at once.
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
        let stopped = run.controller != NodeState::Running || run.tripped;
        if stopped && run.stall + PERIOD * 2 >= timeout {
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
        "every attempt was stopped by a VM stall longer than the {timeout:?} timeouts:\n{}",
        summaries.join("\n")
    );
}

fn command(mode: ValveMode, current_a: f64, counter: u8, cfg: &ProtocolConfig) -> RawFrame {
    let supervisor = if mode == ValveMode::Active {
        NodeState::Running
    } else {
        NodeState::Disarmed
    };
    let msg = Message::ValveCommand(ValveCommand {
        mode,
        current_a,
        ttl_ms: cfg.command_ttl_ms(),
        supervisor,
    });
    encode(&msg, counter, cfg).expect("encodes")
}

/// Sends one valve command with the alive counter `*counter`, then
/// advances it.
fn send_command(bus: &mut SocketCanBus, mode: ValveMode, counter: &mut u8, cfg: &ProtocolConfig) {
    let current_a = if mode == ValveMode::Active {
        0.001
    } else {
        0.0
    };
    let frame = command(mode, current_a, *counter, cfg);
    *counter = (*counter + 1) & 0x0F;
    bus.send(&to_can_frame(&frame).expect("standard id"))
        .expect("send");
}

/// A trace row of ehs-plant: (monotonic time, node state, lateness), ms.
struct Row {
    at_ms: f64,
    fault: bool,
    late_ms: f64,
}

fn trace_rows(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            Row {
                at_ms: f[0].parse::<f64>().expect("mono_ns") / 1e6,
                fault: f[6] == "Fault",
                late_ms: f[7].parse::<f64>().expect("late_us") / 1e3,
            }
        })
        .collect()
}

fn mono_ms() -> f64 {
    monotonic_now().expect("clock").as_secs_f64() * 1e3
}

/// Sends one command; returns the monotonic times (ms) just before and just
/// after the send: the frame was on the bus in between.
fn timed_send(
    bus: &mut SocketCanBus,
    mode: ValveMode,
    counter: &mut u8,
    cfg: &ProtocolConfig,
) -> (f64, f64) {
    let before = mono_ms();
    send_command(bus, mode, counter, cfg);
    (before, mono_ms())
}

#[test]
fn the_plant_deadman_zeroes_the_current_within_3_ms_of_the_last_command() {
    const TRIALS: usize = 20;
    let cfg = ProtocolConfig::new(Config::default().plant.rated_current);
    let deadman_ms = f64::from(cfg.timing.valve_deadman_us) / 1000.0;
    let step_ms = NODE_STEP.as_secs_f64() * 1e3;
    let candump = Candump::start("deadman.log");
    let trace = tmp("deadman-trace.csv");
    let stats_path = tmp("deadman-stats.json");
    let plant = Plant::spawn(&[
        "--trace",
        trace.to_str().expect("utf-8"),
        "--stats",
        stats_path.to_str().expect("utf-8"),
    ]);
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);
    let mut bus = SocketCanBus::open(VCAN0, &[]).expect("send socket");
    let mut counter = 0;
    // Each trial: clear the latch and command current at once (both frames
    // back to back: the node acts on a fault reset even if a newer command
    // follows it in the same poll), then silence. Should this sender stall
    // between the two frames, the node trips before the Active command: that
    // trial is reported as spoiled, and still checked for a justified trip.
    let mut sends = Vec::new();
    for _ in 0..TRIALS {
        let reset = timed_send(&mut bus, ValveMode::FaultReset, &mut counter, &cfg);
        let active = timed_send(&mut bus, ValveMode::Active, &mut counter, &cfg);
        sends.push([reset, active]);
        std::thread::sleep(Duration::from_millis(20));
    }
    plant.stop();
    let frames = candump.stop();
    let rows = trace_rows(&trace);
    let s = stats(&stats_path);

    // Per trial, from the node's trace on the same CLOCK_MONOTONIC: the
    // reset applied (the state leaves Fault), then the step that latched
    // the deadman (the first Fault row after it).
    let mut clean = Vec::new();
    let mut spoiled = Vec::new();
    let mut late_trips = Vec::new();
    for (i, [reset, last]) in sends.iter().enumerate() {
        let end = sends.get(i + 1).map_or(f64::INFINITY, |next| next[0].0);
        let window: Vec<&Row> = rows
            .iter()
            .filter(|r| r.at_ms > reset.0 && r.at_ms < end)
            .collect();
        let cleared = window
            .iter()
            .position(|r| !r.fault)
            .expect("the fault reset clears the latch");
        let trip = window[cleared..]
            .iter()
            .find(|r| r.fault)
            .unwrap_or_else(|| panic!("trial {i}: no deadman trip"));
        let late_trip = trip.late_ms;
        late_trips.push(late_trip);
        if trip.at_ms < last.1 {
            // The Active command may not have been polled before the trip:
            // the node timed the reset out (this sender stalled).
            let gap = trip.at_ms - reset.0;
            assert!(
                gap >= deadman_ms - 2.0 * step_ms,
                "trial {i}: tripped {gap:.3} ms after the reset"
            );
            spoiled.push(gap);
            continue;
        }
        // The step that polled the last command ran at most a step after it, or, if
        // the node stalled, late: the first trace row after the send carries that
        // lateness, whenever it was written (after a stall the node runs its steps
        // back to back, so the row may fall well after the send).
        let from = window.partition_point(|r| r.at_ms < last.0 - step_ms);
        let after = window.partition_point(|r| r.at_ms <= last.1 + 2.0 * step_ms);
        let late_poll = window[from..(after + 1).min(window.len())]
            .iter()
            .map(|r| r.late_ms)
            .fold(0.0, f64::max);
        // The current is zero from the start of the trip step on.
        let max_ms = trip.at_ms - last.0; // the command left at `last.0` at the earliest
        let min_ms = trip.at_ms - last.1; // and at `last.1` at the latest
        clean.push((min_ms, max_ms, late_poll, late_trip));
    }
    println!(
        "deadman over vcan0: {} clean trials (current zeroed after the last command, ms: \
         min..max, node lateness at poll and trip) {clean:.2?}; {} spoiled by a stall \
         of the sender (tripped {spoiled:.2?} ms after a command); plant {} late steps, max \
         wake-up delay {} us",
        clean.len(),
        spoiled.len(),
        s["timing"]["late_steps"],
        s["timing"]["max_late_us"],
    );
    assert_eq!(
        s["node"]["deadman_trips"], TRIALS as u64,
        "one trip per trial"
    );
    assert!(
        clean.len() >= TRIALS / 2,
        "only {} clean trials",
        clean.len()
    );
    // The node trips in the step that would end within one step of the
    // deadline, so it zeroes the current between deadman - 2 steps and
    // deadman after the command (1-3 ms with the VM's 1 ms steps, 2.8-3.0 ms
    // with the default 100 us); later only by its own lateness at the
    // polling and the tripping step, as its trace reports it. No other VM
    // margin; 0.05 ms for the clock reads.
    for &(min_ms, max_ms, late_poll, late_trip) in &clean {
        assert!(
            min_ms <= deadman_ms + late_poll + late_trip + 0.05,
            "zeroed {min_ms:.3} ms after the last command"
        );
        assert!(
            max_ms >= deadman_ms - 2.0 * step_ms - 0.05,
            "tripped early: {max_ms:.3} ms"
        );
    }
    let within = clean.iter().filter(|c| c.0 <= deadman_ms).count();
    println!(
        "deadman over vcan0: {within} of {} clean trials zeroed within 3 ms",
        clean.len()
    );

    // On the bus: one JOINT_COMMAND_TIMEOUT emergency per trip, and sensor
    // frames with DeadmanLatched after each.
    let silents: Vec<u16> = frames
        .iter()
        .filter_map(|(_, f)| match decode(frame_view(f), &cfg).map(|(m, _)| m) {
            Ok(Message::Emergency(e)) if e.fault == FaultCode::JOINT_COMMAND_TIMEOUT => {
                Some(u16::from_le_bytes([e.data[0], e.data[1]]))
            }
            _ => None,
        })
        .collect();
    let mut emergencies = 0;
    let mut latched_reported = 0;
    let mut waiting = false;
    for (_, frame) in &frames {
        match decode(frame_view(frame), &cfg).map(|(m, _)| m) {
            Ok(Message::Emergency(e)) if e.fault == FaultCode::JOINT_COMMAND_TIMEOUT => {
                emergencies += 1;
                waiting = true;
            }
            Ok(Message::Sensor(s)) if waiting && s.status.deadman_latched => {
                latched_reported += 1;
                waiting = false;
            }
            _ => {}
        }
    }
    assert_eq!((emergencies, latched_reported), (TRIALS, TRIALS));
    // By the node's own clock (the emergency's data) the trip came between
    // deadman - 2 steps and deadman - 1 step after it polled the command,
    // later only by the tripping step's lateness.
    assert_eq!(silents.len(), late_trips.len());
    for (&silent_us, &late_trip) in silents.iter().zip(&late_trips) {
        let silent = f64::from(silent_us) / 1e3;
        assert!(
            silent > deadman_ms - 2.0 * step_ms - 0.05,
            "tripped {silent} ms after the poll"
        );
        assert!(
            silent <= deadman_ms - step_ms + late_trip + 0.05,
            "tripped {silent} ms after the poll"
        );
    }
}

#[test]
fn corrupted_replayed_short_and_foreign_frames_are_rejected_and_counted() {
    const EACH: u32 = 10;
    let cfg = ProtocolConfig::new(Config::default().plant.rated_current);
    let trace = tmp("reject-trace.csv");
    let stats_path = tmp("reject-stats.json");
    let plant = Plant::spawn(&[
        "--trace",
        trace.to_str().expect("utf-8"),
        "--stats",
        stats_path.to_str().expect("utf-8"),
    ]);
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);
    let mut bus = SocketCanBus::open(VCAN0, &[]).expect("send socket");
    let mut ticker = Ticker::realtime(PERIOD).expect("clock");
    let mut counter = 0u8;
    // Genuine commands keep the valve disabled; every injected frame would
    // command 80 % current if it were accepted.
    let bad = |counter: u8| command(ValveMode::Active, 0.008, counter, &cfg);
    let cmd_id = StandardId::new(cfg.id(Stream::ValveCommand)).expect("valid");
    let ext_id = ExtendedId::new(u32::from(cfg.id(Stream::ValveCommand))).expect("valid");
    let mut genuine = 0u64;
    let mut genuine_commands =
        |n: u32, bus: &mut SocketCanBus, counter: &mut u8, genuine: &mut u64| {
            for _ in 0..n {
                ticker.tick().expect("clock");
                send_command(bus, ValveMode::Disabled, counter, &cfg);
                *genuine += 1;
            }
        };
    for _ in 0..EACH {
        for kind in 0..8 {
            let frame = command(ValveMode::Disabled, 0.0, counter, &cfg);
            genuine_commands(1, &mut bus, &mut counter, &mut genuine);
            let next = counter;
            let injected = match kind {
                0 => {
                    let mut f = bad(next);
                    f.data[3] ^= 0x08; // one flipped bit
                    to_can_frame(&f).expect("ok")
                }
                1 => {
                    let mut f = bad(next);
                    f.data[4] ^= 0x01; // inverse mismatch behind a valid CRC
                    f.reseal(&cfg).expect("known id");
                    to_can_frame(&f).expect("ok")
                }
                2 => to_can_frame(&frame).expect("ok"), // replay of the last genuine frame
                3 => Frame::new(cmd_id, &bad(next).data[..7]).expect("fits"), // short
                4 => Frame::new_remote(cmd_id, 8).expect("fits"),
                5 => Frame::new(ext_id, &bad(next).data).expect("fits"),
                6 => Frame::new(StandardId::new(0x123).expect("valid"), &bad(next).data)
                    .expect("fits"),
                _ => {
                    // A valid sensor frame put on the command ID.
                    let sensor = Message::Sensor(SensorFrame {
                        status: SensorStatus::default(),
                        angle_rad: Some(0.1),
                        p1_pa: Some(5e6),
                        p2_pa: Some(5e6),
                    });
                    let mut f = encode(&sensor, next, &cfg).expect("encodes");
                    f.id = cmd_id;
                    to_can_frame(&f).expect("ok")
                }
            };
            bus.send(&injected).expect("send");
        }
    }
    genuine_commands(20, &mut bus, &mut counter, &mut genuine);
    // Finally one stale frame far out of sequence: WrongSequence, and the
    // genuine frames after it re-synchronise (not usable for 3 frames).
    let stale = bad((counter + 8) & 0x0F);
    bus.send(&to_can_frame(&stale).expect("ok")).expect("send");
    genuine_commands(100, &mut bus, &mut counter, &mut genuine);
    plant.stop();

    let s = stats(&stats_path);
    let rx = &s["node"]["rx"]["ValveCommand"];
    let l = &s["node"]["link"];
    println!(
        "rejection over vcan0: node ValveCommand counters {rx}, link {l}, deadman trips {}",
        s["node"]["deadman_trips"]
    );
    let n = u64::from(EACH);
    assert_eq!(
        rx["bad_crc"],
        2 * n,
        "flipped bit, and a sensor frame on the command ID"
    );
    assert_eq!(rx["invalid"], n);
    assert_eq!(rx["repeated"], n);
    assert_eq!(rx["bad_length"], n);
    assert_eq!(rx["foreign"], n, "remote frames");
    assert_eq!(l["extended"], n);
    // The kernel filter (the node receives only its protocol IDs) drops the
    // unknown ID before the node sees it.
    assert_eq!(l["unknown_id"], 0);
    assert_eq!(
        rx["wrong_sequence"], 2,
        "the stale frame and the genuine one after it"
    );
    assert_eq!(rx["resync"], 2);
    assert_eq!(rx["ok_some_lost"], 0);
    let usable: u64 = ["initial", "ok"]
        .iter()
        .map(|k| rx[k].as_u64().expect("count"))
        .sum();
    assert_eq!(usable, genuine - 3);

    // No injected frame moved the valve: no current at any node step.
    let text = std::fs::read_to_string(&trace).expect("trace");
    let rows = text.lines().skip(1).count();
    assert!(rows > 100, "{rows} trace rows");
    for line in text.lines().skip(1) {
        let peak: f64 = line
            .split(',')
            .nth(5)
            .expect("peak_current_a")
            .parse()
            .expect("number");
        assert_eq!(peak, 0.0, "the valve moved: {line}");
    }
}

#[test]
fn candump_sees_the_protocol_ids_at_their_rates() {
    let config = Config::default();
    let cfg = config.protocol();
    let plant = Plant::spawn(&[]);
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);
    // The stand-in controller sends a command every period and a heartbeat
    // every 20 ms whatever its state (a VM stall may stop the loop; it then
    // sends Disabled commands at the same rate).
    let mut controller = LoopController::new(&config, &cfg).expect("valid");
    let mut ticker = Ticker::realtime(PERIOD).expect("clock");
    let mut candump = None;
    for cycle in 0..5500u32 {
        if cycle == 500 {
            candump = Some(Candump::start("rates.log"));
        }
        let now = ticker.tick().expect("clock");
        controller.cycle(&mut link, now);
    }
    let frames = candump.expect("started").stop();
    plant.stop();

    let first = frames.first().expect("frames").0;
    let last = frames.last().expect("frames").0;
    let span = last - first;
    let rate = |id: u16| frames.iter().filter(|(_, f)| raw_id(f) == Some(id)).count() as f64 / span;
    let ids = [0x100u16, 0x101, 0x701, 0x702];
    let rates: Vec<(u16, f64)> = ids.into_iter().map(|id| (id, rate(id))).collect();
    println!(
        "candump -L over {span:.3} s: {}; controller {} late cycles, max wake-up delay {:?}",
        rates
            .iter()
            .map(|(id, r)| format!("{id:03X} {r:.1}/s"))
            .collect::<Vec<_>>()
            .join(", "),
        ticker.late_ticks(),
        ticker.max_late()
    );
    let mut emergencies = 0;
    for frame in frames.iter().map(|(_, f)| f) {
        let id = raw_id(frame).expect("standard IDs only");
        assert!(
            decode(frame_view(frame), &cfg).is_ok(),
            "invalid frame {frame}"
        );
        match id {
            0x100 | 0x101 | 0x701 | 0x702 => {}
            // A deadman trip after a VM stall: one emergency frame.
            0x082 => emergencies += 1,
            _ => panic!("unexpected frame {frame}"),
        }
    }
    assert!(
        emergencies <= 1,
        "{emergencies} emergencies: the latch must hold"
    );
    // The loops sleep to absolute deadlines, so their long-run rates hold
    // even when single periods are late; over the 5 s window, 15 % for the
    // emulated VM (a 100 ms stall at the window's end leaves a backlog of
    // 2 %; stalls of that size were seen).
    for (id, r) in &rates {
        let nominal = if *id < 0x700 { 1000.0 } else { 50.0 };
        assert!(
            (0.85 * nominal..=1.15 * nominal).contains(r),
            "{id:03X}: {r:.1}/s"
        );
    }
}

#[test]
fn the_plant_names_a_missing_or_down_interface_and_exits_non_zero() {
    let run = |iface: &str| {
        Command::new(plant_bin())
            .args(["--iface", iface, "--duration", "0.1"])
            .output()
            .expect("runs")
    };
    let missing = run("vcan9");
    assert_eq!(missing.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&missing.stderr).trim(),
        "ehs-plant: error: no such CAN interface 'vcan9'"
    );
    set_link_up(VCAN1, false).expect("set vcan1 down");
    let down = run(VCAN1);
    set_link_up(VCAN1, true).expect("set vcan1 up");
    assert_eq!(down.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&down.stderr).trim(),
        "ehs-plant: error: interface vcan1 is down"
    );
}
