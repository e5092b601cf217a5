//! The files a run writes: the candump record and the trace, through writer threads
//! started before the loop, and the stats at the end; one set per node served.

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

/// Where one node's outputs go: the paths given, or with several nodes each with
/// `-nodeN` before its extension.
#[derive(Clone, Debug, Default)]
pub(crate) struct Paths {
    pub(crate) record: Option<PathBuf>,
    pub(crate) trace: Option<PathBuf>,
    pub(crate) stats: Option<PathBuf>,
}

impl Paths {
    /// The paths of `args` for node `node_id` (`None`: the only node, as given).
    pub(crate) fn of(args: &Args, node_id: Option<u8>) -> Self {
        let each = |path: &Option<PathBuf>| match node_id {
            Some(n) => path.as_deref().map(|p| per_node(p, n)),
            None => path.clone(),
        };
        Self {
            record: each(&args.record),
            trace: each(&args.trace),
            stats: each(&args.stats),
        }
    }
}

/// `path` with `-nodeN` before its extension: `run/trace.csv` to `run/trace-node2.csv`.
fn per_node(path: &Path, node_id: u8) -> PathBuf {
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let name = match path.extension() {
        Some(ext) => format!("{stem}-node{node_id}.{}", ext.to_string_lossy()),
        None => format!("{stem}-node{node_id}"),
    };
    path.with_file_name(name)
}

/// The outputs a run may write, started before the loop.
pub(crate) struct Outputs {
    record: Option<(Writer, PathBuf)>,
    trace: Option<(Writer, PathBuf)>,
}

/// The loop's ends of the outputs: the record's ring (if recording), the trace sink.
pub(crate) type Spawned = (Option<rtrb::Producer<Logged>>, TraceSink, Outputs);

/// Starts the writers of the record (frames stamped by `clock`, on `iface`) and the
/// trace of `paths`.
pub(crate) fn start(paths: &Paths, iface: &str, clock: WallClock) -> anyhow::Result<Spawned> {
    let mut outputs = Outputs {
        record: None,
        trace: None,
    };
    let mut frames = None;
    if let Some(path) = &paths.record {
        let iface = iface.to_owned();
        let (producer, writer) = Writer::spawn(path, None, move |out, e: &Logged| {
            candump_line(out, clock.wall(e.at), &iface, &e.frame)
        })?;
        frames = Some(producer);
        outputs.record = Some((writer, path.clone()));
    }
    let mut trace = TraceSink::default();
    if let Some(path) = &paths.trace {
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

/// Prints the summary (each line after `prefix`) and writes the stats to `path`.
pub(crate) fn write_stats(path: Option<&Path>, prefix: &str, stats: &Value) -> anyhow::Result<()> {
    for line in report::summary_lines(stats) {
        println!("ehs-node: {prefix}{line}");
    }
    if let Some(path) = path {
        let text = serde_json::to_string_pretty(stats)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_node_has_its_own_file_before_the_extension() {
        assert_eq!(
            per_node(Path::new("run/trace.csv"), 2),
            Path::new("run/trace-node2.csv")
        );
        assert_eq!(
            per_node(Path::new("/tmp/a.b.log"), 1),
            Path::new("/tmp/a.b-node1.log")
        );
        assert_eq!(per_node(Path::new("stats"), 4), Path::new("stats-node4"));
    }
}
