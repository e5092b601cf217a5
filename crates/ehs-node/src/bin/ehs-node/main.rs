//! `ehs-node`: the simulated valve/joint node (one or several node ids, `--node-id`), on
//! a SocketCAN interface or, with `--bus memory`, closed around ehsd's own control loop
//! in this process.
//! See `docs/ehs-node.md`.

mod args;
mod closed_loop;
mod nodes;
mod outputs;
mod serve;

use std::process::ExitCode;

use anyhow::{Context as _, bail};
use clap::Parser as _;
use ehs_config::Config;
use ehs_node::clock::stop_on_signals;
use ehs_rt::{RtConfig, Step, apply_current_thread};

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
    let proto = nodes::protocol(args, &config)?;
    let mut specs = Vec::new();
    for node_id in nodes::node_ids(args)? {
        specs.push(nodes::spec(args, &config, &proto, node_id)?);
    }
    if let Some(priority) = args.rt_priority {
        realtime(priority)?;
    }
    match (args.bus, &args.iface) {
        (BusKind::Socketcan, Some(iface)) => serve::socketcan(args, iface, specs, &stop),
        (BusKind::Socketcan, None) => bail!("give --iface IFACE (e.g. vcan0), or --bus memory"),
        (BusKind::Memory, Some(_)) => bail!("--iface and --bus memory exclude each other"),
        (BusKind::Memory, None) => {
            let spec = &specs[0];
            closed_loop::memory(args, &spec.config, &spec.proto, &spec.joint, &stop)
        }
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
