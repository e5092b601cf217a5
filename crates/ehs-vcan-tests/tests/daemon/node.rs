//! The joint node under test: the `ehs-node` process on vcan0, and what it
//! recorded (its trace and its record of frames, both on CLOCK_MONOTONIC).

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus};
use std::time::{Duration, Instant};

use ehs_can::SocketCanBus;
use ehs_link::{ControllerLink, controller_receive_ids};
use ehs_node::clock::monotonic_now;
use ehs_protocol::{Message, ProtocolConfig, Stream, ValveCommand, decode};
use ehs_vcan_tests::candump::read_log;
use ehs_vcan_tests::cpus::{NODE_PRIORITY, may_use_fifo};
use ehs_vcan_tests::{Proc, TraceRow, VCAN0, read_trace, standard_id, tool};
use nix::sys::signal::Signal;
use serde_json::Value;

use crate::clock::ms;
use crate::setup::{Setup, utf8};
use crate::trips::trip_context;

/// The node's step (see the module documentation).
pub(crate) const NODE_STEP: Duration = Duration::from_micros(500);
/// Slack when a record entry is matched to a trace row (both are stamped
/// with the same step time; the record has microsecond resolution).
pub(crate) const MATCH_NS: u64 = 2_000;

/// A frame the node received or sent, at the time of its step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Logged {
    pub(crate) at_ns: u64,
    pub(crate) msg: Message,
    /// The frame's alive counter.
    pub(crate) counter: u8,
}

/// What the node saw and did, after it stopped.
pub(crate) struct NodeView {
    pub(crate) rows: Vec<TraceRow>,
    pub(crate) frames: Vec<Logged>,
    pub(crate) stats: Value,
    /// The share of a CPU the node used.
    pub(crate) cpu: f64,
    /// The node loop's SCHED_FIFO priority, if it had one.
    pub(crate) priority: Option<i32>,
}

impl NodeView {
    pub(crate) fn commands(&self) -> impl Iterator<Item = (u64, ValveCommand)> + '_ {
        self.counted_commands().map(|(at, c, _)| (at, c))
    }

    /// The valve commands with their alive counters.
    pub(crate) fn counted_commands(&self) -> impl Iterator<Item = (u64, ValveCommand, u8)> + '_ {
        self.frames.iter().filter_map(|f| match f.msg {
            Message::ValveCommand(c) => Some((f.at_ns, c, f.counter)),
            _ => None,
        })
    }
}

/// One node the ehs-node process serves: its protocol and its outputs.
struct NodeFiles {
    cfg: ProtocolConfig,
    trace: PathBuf,
    record: PathBuf,
    stats: PathBuf,
}

/// The ehs-node process on vcan0, serving one node or several, with each
/// node's trace, record and stats.
pub(crate) struct Plant {
    proc: Proc,
    priority: Option<i32>,
    nodes: Vec<NodeFiles>,
}

impl Plant {
    /// The node of node id 1 (the binary's default), as the configuration
    /// has it.
    pub(crate) fn spawn(setup: &Setup, tag: &str) -> Self {
        Self::spawn_nodes(setup, tag, &[], &[])
    }

    /// One ehs-node process serving `node_ids` (`--node-id` each; none: the
    /// default, node id 1), with `extra` arguments (fault injection). With
    /// several node ids each node writes its own files (`-nodeN` before the
    /// extension, docs/ehs-node.md).
    pub(crate) fn spawn_nodes(setup: &Setup, tag: &str, node_ids: &[u8], extra: &[&str]) -> Self {
        let trace = setup.path(&format!("{tag}-trace.csv"));
        let record = setup.path(&format!("{tag}-record.log"));
        let stats = setup.path(&format!("{tag}-stats.json"));
        let step_us = NODE_STEP.as_micros().to_string();
        let mut command = Command::new(tool("EHS_NODE_BIN", "ehs-node"));
        command
            .args(["--iface", VCAN0, "--step-us", &step_us])
            .args(["--config", utf8(&setup.config)])
            .args(["--trace", utf8(&trace)])
            .args(["--record", utf8(&record)])
            .args(["--stats", utf8(&stats)]);
        for id in node_ids {
            command.args(["--node-id", &id.to_string()]);
        }
        command.args(extra);
        // The node's loop at its real-time priority where permitted (see
        // `ehs_vcan_tests::cpus`); its threads inherit this thread's CPU
        // (NODE_CPU when pinned; ehsd runs on LOOP_CPU, see `setup.rs`).
        let priority = may_use_fifo(NODE_PRIORITY).then_some(NODE_PRIORITY);
        if let Some(priority) = priority {
            command.args(["--rt-priority", &priority.to_string()]);
        }
        let proc = Proc::spawn(
            format!("ehs-node {tag}"),
            &mut command,
            setup.path(&format!("{tag}-plant.log")),
        )
        .expect("ehs-node starts");
        let nodes = match node_ids {
            [] => vec![NodeFiles {
                cfg: setup.cfg,
                trace,
                record,
                stats,
            }],
            [id] => vec![NodeFiles {
                cfg: setup.node_cfg(*id),
                trace,
                record,
                stats,
            }],
            ids => ids
                .iter()
                .map(|&id| NodeFiles {
                    cfg: setup.node_cfg(id),
                    trace: per_node(&trace, id),
                    record: per_node(&record, id),
                    stats: per_node(&stats, id),
                })
                .collect(),
        };
        let plant = Self {
            proc,
            priority,
            nodes,
        };
        for node in &plant.nodes {
            plant.wait_for_sensor_frames(&node.cfg);
        }
        plant
    }

    /// Polls (as a second controller-side receiver) until the node's first
    /// sensor frame arrives.
    fn wait_for_sensor_frames(&self, cfg: &ProtocolConfig) {
        let bus = SocketCanBus::open(VCAN0, &controller_receive_ids(cfg))
            .unwrap_or_else(|e| panic!("{e}"));
        let mut link = ControllerLink::new(bus, cfg).expect("valid protocol config");
        let deadline = Instant::now() + Duration::from_secs(10);
        while link.latest_sensor().is_none() {
            assert!(
                Instant::now() < deadline,
                "no sensor frame from ehs-node (node id {}) within 10 s:\n{}",
                cfg.node_id(),
                self.proc.log_tail()
            );
            std::thread::sleep(Duration::from_millis(1));
            link.poll(monotonic_now().expect("clock"));
        }
    }

    /// SIGTERM (the node then completes its outputs), then its exit status.
    fn terminate(&mut self) -> ExitStatus {
        self.proc.signal(Signal::SIGTERM).expect("signal ehs-node");
        self.proc
            .wait(Duration::from_secs(20))
            .expect("ehs-node exits")
    }

    /// Each node's outputs, read after the process exited.
    fn outputs(&self, cpu: f64) -> Vec<NodeView> {
        self.nodes
            .iter()
            .map(|n| {
                let stats: Value = serde_json::from_str(&read(&n.stats)).expect("stats JSON");
                let rows = trace_rows(&n.trace);
                let frames = record_frames(&n.record, &rows, &n.cfg);
                NodeView {
                    rows,
                    frames,
                    stats,
                    cpu,
                    priority: self.priority,
                }
            })
            .collect()
    }

    /// Stops the node and summarises each node's timing and its last deadman
    /// trips (for a run that faulted before the signal).
    pub(crate) fn diagnose(mut self) -> String {
        let cpu = self.proc.cpu_share();
        let status = self.terminate();
        if !status.success() {
            return format!("ehs-node failed ({status}):\n{}", self.proc.log_tail());
        }
        let views = self.outputs(f64::NAN);
        let several = views.len() > 1;
        let each = views.iter().zip(&self.nodes).map(|(node, files)| {
            let s = &node.stats;
            let trips: Vec<usize> = (1..node.rows.len())
                .filter(|&i| node.rows[i].fault && !node.rows[i - 1].fault)
                .collect();
            let last: Vec<String> = trips[trips.len().saturating_sub(2)..]
                .iter()
                .map(|&i| trip_context(node, i))
                .collect();
            let which = match several {
                true => format!("node id {}, ", files.cfg.node_id()),
                false => String::new(),
            };
            format!(
                "node ({which}{}): {:.0} % of a CPU, {} of {} steps late by more than a step, \
                 max wake-up delay {} us, {} trips, command receive counters {}; {}",
                scheduling(self.priority),
                cpu * 100.0,
                s["timing"]["late_steps"],
                s["timing"]["steps"],
                s["timing"]["max_late_us"],
                trips.len(),
                s["node"]["rx"]["ValveCommand"],
                last.join("; ")
            )
        });
        each.collect::<Vec<_>>().join(" || ")
    }

    /// Stops the process with SIGTERM and reads each node's outputs (in the
    /// order of the node ids); panics unless it exits successfully.
    pub(crate) fn stop_all(mut self) -> Vec<NodeView> {
        let cpu = self.proc.cpu_share();
        let status = self.terminate();
        assert!(
            status.success(),
            "ehs-node failed ({status}):\n{}",
            self.proc.log_tail()
        );
        self.outputs(cpu)
    }

    /// [`stop_all`](Self::stop_all) of a process serving one node: its
    /// outputs.
    pub(crate) fn stop(self) -> NodeView {
        let mut views = self.stop_all();
        assert_eq!(views.len(), 1, "stop() of a process serving several nodes");
        views.remove(0)
    }
}

/// `path` with `-nodeN` before its extension, as ehs-node names the files of
/// node id N when it serves several.
fn per_node(path: &Path, node_id: u8) -> PathBuf {
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .expect("UTF-8 name");
    let ext = path
        .extension()
        .and_then(|s| s.to_str())
        .expect("an extension");
    path.with_file_name(format!("{stem}-node{node_id}.{ext}"))
}

/// The text of the file at `path`.
pub(crate) fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn trace_rows(path: &Path) -> Vec<TraceRow> {
    let rows = read_trace(path).expect("the node's trace");
    assert!(
        rows.len() > 100,
        "{} trace rows in {}",
        rows.len(),
        path.display()
    );
    rows
}

/// The index of the row nearest to `at_ns`, if within [`MATCH_NS`].
pub(crate) fn row_index(rows: &[TraceRow], at_ns: u64) -> Option<usize> {
    let i = rows.partition_point(|r| r.at_ns < at_ns);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter(|&j| j < rows.len())
        .min_by_key(|&j| rows[j].at_ns.abs_diff(at_ns))
        .filter(|&j| rows[j].at_ns.abs_diff(at_ns) <= MATCH_NS)
}

/// Parses the node's record and puts its entries on CLOCK_MONOTONIC. The
/// trace row and the sensor frame of a step carry the same step time, so the
/// first pair gives the wall-to-monotonic offset, and every other sensor
/// frame must then land on a row (else the two do not line up, and the test
/// says so rather than guess).
fn record_frames(path: &Path, rows: &[TraceRow], cfg: &ProtocolConfig) -> Vec<Logged> {
    let entries = read_log(path).expect("the node's record");
    let sensor_id = cfg.id(Stream::Sensor);
    let sensor_entries = || {
        entries
            .iter()
            .filter(move |e| standard_id(&e.frame) == Some(sensor_id))
    };
    let first_us = sensor_entries()
        .next()
        .unwrap_or_else(|| panic!("no sensor frame in {}", path.display()))
        .wall_us;
    let offset_us = i128::from(first_us) - i128::from(rows[0].at_ns / 1000);
    let at_ns =
        |wall_us: u64| u64::try_from((i128::from(wall_us) - offset_us) * 1000).expect("after boot");
    for entry in sensor_entries() {
        let at = at_ns(entry.wall_us);
        assert!(
            row_index(rows, at).is_some(),
            "{}: the sensor frame at {:.3} ms matches no trace row: record and trace do not line up",
            path.display(),
            ms(at)
        );
    }
    entries
        .iter()
        .map(|entry| {
            let (msg, counter) = decode(&entry.frame, cfg)
                .unwrap_or_else(|e| panic!("undecodable frame {} in the record: {e}", entry.frame));
            Logged {
                at_ns: at_ns(entry.wall_us),
                msg,
                counter,
            }
        })
        .collect()
}

/// `SCHED_FIFO 70`, or `normal priority`.
fn scheduling(priority: Option<i32>) -> String {
    priority.map_or_else(|| "normal priority".into(), |p| format!("SCHED_FIFO {p}"))
}

/// `node (SCHED_FIFO 70): 45 % of a CPU, 12 of 9000 steps late by more than
/// a step, max wake-up delay 5000 us; sensor ticks more than a step late: 3,
/// the latest 2.1 ms late at 152.0 ms into the trace`.
pub(crate) fn node_load(node: &NodeView) -> String {
    let t = &node.stats["timing"];
    let step_ms = NODE_STEP.as_secs_f64() * 1e3;
    let start = node.rows.first().map_or(0, |r| r.at_ns);
    let late: Vec<&TraceRow> = node.rows.iter().filter(|r| r.late_ms > step_ms).collect();
    let worst = late
        .iter()
        .max_by(|a, b| a.late_ms.total_cmp(&b.late_ms))
        .map_or(String::new(), |r| {
            format!(
                ", the latest {:.3} ms late at {:.1} ms into the trace (CLOCK_MONOTONIC {:.3} s)",
                r.late_ms,
                ms(r.at_ns - start),
                r.at_ns as f64 / 1e9
            )
        });
    format!(
        "node ({}): {:.0} % of a CPU, {} of {} steps late by more than a step, max wake-up \
         delay {} us; sensor ticks more than a step late: {}{worst}",
        scheduling(node.priority),
        node.cpu * 100.0,
        t["late_steps"],
        t["steps"],
        t["max_late_us"],
        late.len()
    )
}
