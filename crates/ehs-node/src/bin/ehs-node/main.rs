//! `ehs-node`: the simulated valve/joint node, on a SocketCAN interface or, with
//! `--bus memory`, closed around ehsd's own control loop in this process.
//! See `docs/ehs-node.md`.

mod args;
mod closed_loop;
mod outputs;

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Context as _, bail};
use clap::Parser as _;
use ehs_can::SocketCanBus;
use ehs_config::Config;
use ehs_link::{JointNodeLink, joint_receive_ids};
use ehs_node::clock::stop_on_signals;
use ehs_node::node::{JointNode, NodeOptions};
use ehs_node::record::{RecordingBus, WallClock};
use ehs_node::report;
use ehs_node::run::{Until, run_node, steps_in};
use ehs_node::sim::SimJoint;
use ehs_protocol::ProtocolConfig;
use ehs_rt::{PeriodicTimer, RtConfig, Step, apply_current_thread};
use serde_json::json;

use args::{Args, BusKind};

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
    let joint = SimJoint {
        initial_angle_rad,
        valve_faults: args.faults.valve(),
        faults: args.faults.config(),
        step: Duration::from_micros(args.step_us),
        ..SimJoint::new(&config.plant)
    };
    let options = NodeOptions {
        faults: joint.faults,
        valve_faults: joint.valve_faults,
        step: joint.step,
        ..NodeOptions::new(&proto, initial_angle_rad)
    };
    // Checks every node setting, whichever mode runs it.
    let node = JointNode::new(&config.plant, &proto, &options)?;
    if let Some(priority) = args.rt_priority {
        realtime(priority)?;
    }
    match (args.bus, &args.iface) {
        (BusKind::Socketcan, Some(iface)) => socketcan(args, iface, &config, &proto, node, &stop),
        (BusKind::Socketcan, None) => bail!("give --iface IFACE (e.g. vcan0), or --bus memory"),
        (BusKind::Memory, Some(_)) => bail!("--iface and --bus memory exclude each other"),
        (BusKind::Memory, None) => closed_loop::memory(args, &config, &proto, &joint, &stop),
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

/// The node on a SocketCAN interface, on its own step loop.
fn socketcan(
    args: &Args,
    iface: &str,
    config: &Config,
    proto: &ProtocolConfig,
    mut node: JointNode,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let bus = SocketCanBus::open(iface, &joint_receive_ids(proto))?;
    let step_ns = u64::try_from(node.step_period().as_nanos()).context("node step")?;
    let mut timer = PeriodicTimer::start(step_ns).context("CLOCK_MONOTONIC")?;
    let started = Duration::from_nanos(timer.next_deadline_ns() - step_ns);
    let (frames, mut trace, outputs) = outputs::start(args, iface, WallClock::anchored(started))?;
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
    let result = run_node(&mut node, &mut link, &mut timer, until, &mut trace);
    link.bus_mut().close();
    trace.close();
    let counters = result.context("the real-time loop failed")?;
    let mut stats = json!({
        "mode": "socketcan",
        "iface": iface,
        "started_at_mono_ns": started.as_nanos() as u64,
        "timing": report::timing_json(&counters),
        "node": report::node_json(&node, &link),
    });
    let finished = outputs::finish(outputs, link.bus().lost(), trace.lost(), &mut stats);
    outputs::write_stats(args.stats.as_deref(), &stats)?;
    finished
}
