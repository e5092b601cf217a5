//! The files a run writes: the candump record and the trace, through writer threads
//! started before the loop, and the stats at the end.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use ehs_node::record::{Logged, WallClock, Writer, candump_line};
use ehs_node::report;
use ehs_node::run::{TraceRow, TraceSink};
use serde_json::{Value, json};

use crate::args::Args;

/// Header of the `--trace` CSV.
const TRACE_HEADER: &str =
    "mono_ns,theta_rad,omega_rad_s,pl_pa,current_a,peak_current_a,node_state,late_us";

/// The outputs a run may write, started before the loop.
pub(crate) struct Outputs {
    record: Option<(Writer, PathBuf)>,
    trace: Option<(Writer, PathBuf)>,
}

/// The loop's ends of the outputs: the record's ring (if recording), the trace sink.
pub(crate) type Spawned = (Option<rtrb::Producer<Logged>>, TraceSink, Outputs);

/// Starts the writers of `--record` (frames stamped by `clock`, on `iface`) and
/// `--trace`.
pub(crate) fn start(args: &Args, iface: &str, clock: WallClock) -> anyhow::Result<Spawned> {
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
pub(crate) fn finish(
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

/// Prints the summary and writes `--stats`.
pub(crate) fn write_stats(path: Option<&Path>, stats: &Value) -> anyhow::Result<()> {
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
