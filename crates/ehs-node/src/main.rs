//! `ehs-node`: the simulated valve/joint node, on a SocketCAN interface or,
//! with `--bus memory`, closed around an SMC-SP controller in this process.
//! See `docs/ehs-node.md`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Context as _, bail};
use clap::{Parser, ValueEnum};
use ehs_can::{MemoryBus, SocketCanBus};
use ehs_config::Config;
use ehs_link::{ControllerLink, JointNodeLink, joint_receive_ids};
use ehs_node::clock::{Ticker, stop_on_signals};
use ehs_node::controller::LoopController;
use ehs_node::faults::{BadAngle, BadAngleKind, FaultConfig};
use ehs_node::node::{JointNode, NodeOptions};
use ehs_node::record::{Logged, RecordingBus, WallClock, Writer, candump_line};
use ehs_node::report;
use ehs_node::run::{
    TraceRow, TraceSink, Until, run_closed_loop, run_node, steps_in, steps_per_period,
};
use ehs_node::valve_fault::ValveFaults;
use ehs_protocol::ProtocolConfig;
use ehs_rt::{RtConfig, Step, apply_current_thread};
use serde_json::{Value, json};

/// Interface name written in the record of a memory-bus run.
const MEMORY_IFACE: &str = "mem0";
/// Frames the in-memory bus holds per direction.
const MEMORY_BUS_CAPACITY: usize = 1024;
/// Header of the `--trace` CSV.
const TRACE_HEADER: &str =
    "mono_ns,theta_rad,omega_rad_s,pl_pa,current_a,peak_current_a,node_state,late_us";

#[derive(Debug, Parser)]
#[command(
    name = "ehs-node",
    version,
    about = "Simulated valve/joint node of the ehsd hip actuator (see docs/ehs-node.md)"
)]
struct Args {
    /// SocketCAN interface to serve as the joint node, e.g. vcan0.
    #[arg(long, value_name = "IFACE")]
    iface: Option<String>,
    /// `memory`: run the node and an SMC-SP controller in this process on the
    /// in-memory bus (needs --duration).
    #[arg(long, value_enum, default_value_t = BusKind::Socketcan)]
    bus: BusKind,
    /// ehsd configuration: its [plant], [bus.protocol], [controller] and
    /// [reference] (the last two with --bus memory); default: the built-in
    /// defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long, value_name = "S", value_parser = positive_seconds)]
    duration: Option<Duration>,
    /// With --bus memory: run in simulated time, as fast as possible.
    #[arg(long)]
    fast: bool,
    /// Write every frame the node receives and sends to FILE (candump log).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Write the true plant state at every sensor tick to FILE (CSV).
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// Write the run's counters to FILE (JSON) at exit.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    /// Deadman time, ms (default: the protocol's valve_deadman_us, 3 ms).
    #[arg(long, value_name = "MS")]
    deadman_ms: Option<u32>,
    /// Node step, us: how often it polls the bus, checks the deadman and
    /// advances the plant (100..=1000, dividing 1000; the plant is always
    /// integrated in 100 us substeps).
    #[arg(long, value_name = "US", default_value_t = 100)]
    step_us: u64,
    /// Run the loop at this SCHED_FIFO priority (1..=99), with memory locked
    /// and the stack pre-faulted (default: the normal scheduler).
    #[arg(long, value_name = "PRIO")]
    rt_priority: Option<i32>,
    /// Initial joint angle, deg (default: the reference's angle at t = 0).
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    initial_angle_deg: Option<f64>,
    #[command(flatten)]
    faults: FaultArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BusKind {
    /// A SocketCAN interface (--iface).
    Socketcan,
    /// The in-memory bus, with the controller in this process.
    Memory,
}

#[derive(Debug, clap::Args)]
#[command(next_help_heading = "Fault injection (on the Sensor stream unless stated)")]
struct FaultArgs {
    /// Drop every Nth sensor frame.
    #[arg(long, value_name = "N", default_value_t = 0)]
    drop_every: u32,
    /// Drop each sensor frame with probability P.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    drop_fraction: f64,
    /// Seed of the random drops and jitter.
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    seed: u64,
    /// From S seconds on, repeat one alive counter (fresh data, valid CRC).
    #[arg(long, value_name = "S", value_parser = seconds)]
    freeze_counter_after: Option<Duration>,
    /// Corrupt the CRC of every Nth sensor frame.
    #[arg(long, value_name = "N", default_value_t = 0)]
    corrupt_crc_every: u32,
    /// Delay each sensor frame by a random 0..=US microseconds (whole node
    /// steps, at most the sensor period less one step).
    #[arg(long, value_name = "US", default_value_t = 0)]
    jitter_us: u64,
    /// From S seconds on, send nothing at all (every stream).
    #[arg(long, value_name = "S", value_parser = seconds)]
    silent_after: Option<Duration>,
    /// Report a wrong angle: out-of-range (3.2767 rad) or invalid (NaN code).
    #[arg(long, value_enum, value_name = "KIND")]
    bad_angle: Option<BadAngleArg>,
    /// When the wrong angle starts, s.
    #[arg(long, value_name = "S", value_parser = seconds, default_value = "0")]
    bad_angle_after: Duration,
    /// From S seconds on, the valve's flow has the opposite sign of the
    /// commanded current (a miswired or reversed valve; acts on the plant).
    #[arg(long, value_name = "S", value_parser = seconds)]
    reversed_valve_after: Option<Duration>,
    /// From S seconds on, the spool stays at its opening then, whatever is
    /// commanded (a stuck valve; acts on the plant).
    #[arg(long, value_name = "S", value_parser = seconds)]
    stuck_valve_after: Option<Duration>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BadAngleArg {
    OutOfRange,
    Invalid,
}

impl FaultArgs {
    fn valve(&self) -> ValveFaults {
        ValveFaults {
            reversed_after: self.reversed_valve_after,
            stuck_after: self.stuck_valve_after,
        }
    }

    fn config(&self) -> FaultConfig {
        FaultConfig {
            drop_every: self.drop_every,
            drop_fraction: self.drop_fraction,
            seed: self.seed,
            freeze_counter_after: self.freeze_counter_after,
            corrupt_crc_every: self.corrupt_crc_every,
            jitter: Duration::from_micros(self.jitter_us),
            silent_after: self.silent_after,
            bad_angle: self.bad_angle.map(|kind| BadAngle {
                kind: match kind {
                    BadAngleArg::OutOfRange => BadAngleKind::OutOfRange,
                    BadAngleArg::Invalid => BadAngleKind::Invalid,
                },
                after: self.bad_angle_after,
            }),
        }
    }
}

fn seconds(text: &str) -> Result<Duration, String> {
    let s: f64 = text
        .parse()
        .map_err(|_| format!("not a number of seconds: {text}"))?;
    Duration::try_from_secs_f64(s)
        .map_err(|_| format!("must be a finite number >= 0 s, got {text}"))
}

fn positive_seconds(text: &str) -> Result<Duration, String> {
    match seconds(text)? {
        d if d.is_zero() => Err("must be > 0 s".into()),
        d => Ok(d),
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("ehs-node: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    // First, so that every thread started later has the signals blocked.
    let stop = stop_on_signals().context("cannot set up signal handling")?;
    let config = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    let mut proto = config.protocol();
    if let Some(ms) = args.deadman_ms {
        proto.timing.valve_deadman_us = ms.saturating_mul(1000);
    }
    proto.validate().map_err(|e| {
        anyhow::anyhow!(
            "{e}{}",
            if args.deadman_ms.is_some() {
                " (--deadman-ms)"
            } else {
                ""
            }
        )
    })?;
    let initial_angle_rad = match args.initial_angle_deg {
        Some(deg) => deg.to_radians(),
        None => {
            let reference = config
                .reference
                .trajectory
                .build_within(&config.reference, &config.path_limits())?;
            reference.sample(0.0).pos_rad
        }
    };
    let options = NodeOptions {
        faults: args.faults.config(),
        valve_faults: args.faults.valve(),
        step: Duration::from_micros(args.step_us),
        ..NodeOptions::new(&proto, initial_angle_rad)
    };
    let node = JointNode::new(&config.plant, &proto, &options)?;
    if let Some(priority) = args.rt_priority {
        realtime(priority)?;
    }
    match (args.bus, &args.iface) {
        (BusKind::Socketcan, Some(iface)) => socketcan(args, iface, &config, &proto, node, &stop),
        (BusKind::Socketcan, None) => bail!("give --iface IFACE (e.g. vcan0), or --bus memory"),
        (BusKind::Memory, Some(_)) => bail!("--iface and --bus memory exclude each other"),
        (BusKind::Memory, None) => memory(args, &config, &proto, node, &stop),
    }
}

/// SCHED_FIFO at `priority` and locked memory for this (the loop's) thread;
/// the writer threads started later stay SCHED_OTHER.
fn realtime(priority: i32) -> anyhow::Result<()> {
    let cfg = RtConfig {
        priority,
        // A simulator must not keep every CPU of the machine out of idle.
        limit_cpu_latency: false,
        ..RtConfig::default()
    };
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("--rt-priority: {e}"))?;
    let report = apply_current_thread(&cfg);
    for (what, step) in [
        ("SCHED_FIFO", &report.scheduling),
        ("locking memory", &report.lock_memory),
    ] {
        if let Step::Failed { error, .. } = step {
            bail!("--rt-priority {priority}: {what} failed: {error}");
        }
    }
    Ok(())
}

/// The outputs a run may write, started before the loop.
struct Outputs {
    record: Option<(Writer, PathBuf)>,
    trace: Option<(Writer, PathBuf)>,
}

type Spawned = (Option<rtrb::Producer<Logged>>, TraceSink, Outputs);

fn start_outputs(args: &Args, iface: &str, clock: WallClock) -> anyhow::Result<Spawned> {
    let mut outputs = Outputs {
        record: None,
        trace: None,
    };
    let mut frames = None;
    if let Some(path) = &args.record {
        let iface = iface.to_owned();
        let (producer, writer) = Writer::spawn(path, None, move |out, e: &Logged| {
            candump_line(out, clock.wall(e.at), &iface, &e.frame)
        })?;
        frames = Some(producer);
        outputs.record = Some((writer, path.clone()));
    }
    let mut trace = TraceSink::default();
    if let Some(path) = &args.trace {
        let (producer, writer) = Writer::spawn(path, Some(TRACE_HEADER), |out, r: &TraceRow| {
            let s = &r.truth.state;
            writeln!(
                out,
                "{},{},{},{},{},{},{:?},{}",
                r.at.as_nanos(),
                s.theta_rad,
                s.omega_rad_s,
                s.pl_pa,
                r.truth.current_a,
                r.truth.peak_current_a,
                r.truth.node_state,
                r.truth.late.as_micros()
            )
        })?;
        trace = TraceSink::new(Some(producer));
        outputs.trace = Some((writer, path.clone()));
    }
    Ok((frames, trace, outputs))
}

/// Waits for the writers and adds their counts to `stats`; fails if a
/// writer failed or lost entries.
fn finish_outputs(
    outputs: Outputs,
    record_lost: u64,
    trace_lost: u64,
    stats: &mut Value,
) -> anyhow::Result<()> {
    let mut problems = Vec::new();
    for (key, output, lost) in [
        ("record", outputs.record, record_lost),
        ("trace", outputs.trace, trace_lost),
    ] {
        let Some((writer, path)) = output else {
            continue;
        };
        let written = writer.finish()?;
        stats[key] =
            json!({ "path": path.display().to_string(), "written": written, "lost": lost });
        if lost > 0 {
            problems.push(format!(
                "{} is incomplete: {lost} entries lost (writer too slow)",
                path.display()
            ));
        }
    }
    match problems.is_empty() {
        true => Ok(()),
        false => bail!(problems.join("; ")),
    }
}

fn write_stats(path: Option<&Path>, stats: &Value) -> anyhow::Result<()> {
    for line in report::summary_lines(stats) {
        println!("ehs-node: {line}");
    }
    if let Some(path) = path {
        let text = serde_json::to_string_pretty(stats)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn socketcan(
    args: &Args,
    iface: &str,
    config: &Config,
    proto: &ProtocolConfig,
    mut node: JointNode,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let bus = SocketCanBus::open(iface, &joint_receive_ids(proto))?;
    let mut ticker = Ticker::realtime(node.step_period())?;
    let (frames, mut trace, outputs) =
        start_outputs(args, iface, WallClock::anchored(ticker.start()))?;
    let mut link = JointNodeLink::new(RecordingBus::new(bus, frames), proto)?;
    println!(
        "ehs-node: joint node on {iface} (deadman {} ms, reported dead time {} s)",
        proto.timing.valve_deadman_us / 1000,
        config.plant.dead_time_s
    );
    let until = Until {
        steps: args.duration.map(|d| steps_in(d, node.step_period())),
        stop,
    };
    let result = run_node(&mut node, &mut link, &mut ticker, until, &mut trace);
    link.bus_mut().close();
    trace.close();
    let mut stats = json!({
        "mode": "socketcan",
        "iface": iface,
        "started_at_mono_ns": ticker.start().as_nanos() as u64,
        "timing": report::timing_json(&ticker),
        "node": report::node_json(&node, &link),
    });
    result.context("the real-time loop failed")?;
    let finished = finish_outputs(outputs, link.bus().lost(), trace.lost(), &mut stats);
    write_stats(args.stats.as_deref(), &stats)?;
    finished
}

fn memory(
    args: &Args,
    config: &Config,
    proto: &ProtocolConfig,
    mut node: JointNode,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let Some(duration) = args.duration else {
        bail!("--bus memory needs --duration S");
    };
    let step = node.step_period();
    let control_every = steps_per_period(config.controller.period_s, step).with_context(|| {
        format!(
            "[controller] period_s: must be a whole number of node steps ({} us), got {} s",
            step.as_micros(),
            config.controller.period_s
        )
    })?;
    let mut controller = LoopController::new(config, proto)?;
    let (a, b) = MemoryBus::pair(MEMORY_BUS_CAPACITY);
    let mut ticker = if args.fast {
        Ticker::simulated(step)
    } else {
        Ticker::realtime(step)?
    };
    let clock = WallClock::anchored(ticker.start());
    let (frames, mut trace, outputs) = start_outputs(args, MEMORY_IFACE, clock)?;
    let mut node_link = JointNodeLink::new(RecordingBus::new(b, frames), proto)?;
    let mut controller_link = ControllerLink::new(a, proto)?;
    let until = Until {
        steps: Some(steps_in(duration, step)),
        stop,
    };
    let result = run_closed_loop(
        &mut node,
        &mut node_link,
        &mut controller,
        &mut controller_link,
        control_every,
        &mut ticker,
        until,
        &mut trace,
    );
    node_link.bus_mut().close();
    trace.close();
    let tracking = result.context("the real-time loop failed")?;
    let mut stats = json!({
        "mode": "memory",
        "simulated_time": args.fast,
        "timing": report::timing_json(&ticker),
        "node": report::node_json(&node, &node_link),
        "controller": report::controller_json(&controller, &controller_link),
        "tracking": report::tracking_json(&tracking),
    });
    let finished = finish_outputs(outputs, node_link.bus().lost(), trace.lost(), &mut stats);
    write_stats(args.stats.as_deref(), &stats)?;
    finished?;
    if controller.state() != ehs_protocol::NodeState::Running
        || node.deadman_latched()
        || node.heartbeat_lost()
    {
        bail!(
            "the closed loop stopped: controller {:?} ({}), node {:?} ({})",
            controller.state(),
            controller.fault().name().unwrap_or("no fault"),
            node.node_state(),
            node.fault().name().unwrap_or("no fault")
        );
    }
    Ok(())
}
