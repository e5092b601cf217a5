//! `--iface`: the nodes served on a SocketCAN interface, each on its own socket (opened
//! with its node id's receive IDs) with its own record, trace and stats, all stepped by
//! one real-time loop (`ehs_node::run::run_nodes`).

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context as _;
use ehs_can::SocketCanBus;
use ehs_link::{JointNodeLink, joint_receive_ids};
use ehs_node::record::{RecordingBus, WallClock};
use ehs_node::report;
use ehs_node::run::{Served, Until, run_nodes, steps_in};
use ehs_rt::PeriodicTimer;
use serde_json::json;

use crate::args::Args;
use crate::nodes::NodeSpec;
use crate::outputs::{self, Paths};

/// Serves every node of `specs` on `iface` until `--duration` or a signal, then writes
/// each node's outputs; an error if the loop or any node's outputs failed.
pub(crate) fn socketcan(
    args: &Args,
    iface: &str,
    specs: Vec<NodeSpec>,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let several = specs.len() > 1;
    let mut buses = Vec::with_capacity(specs.len());
    for spec in &specs {
        let bus = SocketCanBus::open(iface, &joint_receive_ids(&spec.proto))?;
        buses.push(bus);
    }
    let step = specs[0].node.step_period();
    let step_ns = u64::try_from(step.as_nanos()).context("node step")?;
    let mut timer = PeriodicTimer::start(step_ns).context("CLOCK_MONOTONIC")?;
    let started = Duration::from_nanos(timer.next_deadline_ns() - step_ns);
    let mut served = Vec::with_capacity(specs.len());
    let mut files = Vec::with_capacity(specs.len());
    for (spec, bus) in specs.into_iter().zip(buses) {
        let paths = Paths::of(args, several.then_some(spec.node_id));
        let (frames, trace, outputs) = outputs::start(&paths, iface, WallClock::anchored(started))?;
        let link = JointNodeLink::new(RecordingBus::new(bus, frames), &spec.proto)?;
        println!(
            "ehs-node: joint node on {iface}, node id {} (deadman {} ms, reported dead time {} s)",
            spec.node_id,
            spec.proto.timing.valve_deadman_us / 1000,
            spec.config.plant.dead_time_s
        );
        served.push(Served {
            node: spec.node,
            link,
            trace,
        });
        files.push((spec.node_id, paths, outputs));
    }
    let until = Until {
        steps: args.duration.map(|d| steps_in(d, step)),
        stop,
    };
    let result = run_nodes(&mut served, &mut timer, until);
    for s in &mut served {
        s.link.bus_mut().close();
        s.trace.close();
    }
    let counters = result.context("the real-time loop failed")?;
    let mut first_error = None;
    for (s, (node_id, paths, outputs)) in served.iter().zip(files) {
        let mut stats = json!({
            "mode": "socketcan",
            "iface": iface,
            "node_id": node_id,
            "started_at_mono_ns": started.as_nanos() as u64,
            "timing": report::timing_json(&counters),
            "node": report::node_json(&s.node, &s.link),
        });
        let finished = outputs::finish(outputs, s.link.bus().lost(), s.trace.lost(), &mut stats);
        let prefix = match several {
            true => format!("node id {node_id}: "),
            false => String::new(),
        };
        let written = outputs::write_stats(paths.stats.as_deref(), &prefix, &stats);
        if let Err(e) = written.and(finished) {
            first_error.get_or_insert(e);
        }
    }
    first_error.map_or(Ok(()), Err)
}
