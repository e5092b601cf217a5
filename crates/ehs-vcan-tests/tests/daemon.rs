//! The `ehsd` binary against the `ehs-plant` joint node on vcan0: a running
//! daemon killed with SIGKILL, stopped with SIGSTOP for 100 ms, and
//! restarted. The node's 3 ms valve deadman must zero the current, latch, and
//! stay latched: neither a resumed nor a restarted daemon re-energises the
//! valve by itself. Run with `cargo xtask vcan-test` (one test thread: all
//! tests share vcan0).
//!
//! Each attempt starts a fresh ehs-plant and ehsd on the socketcan backend,
//! arms and starts ehsd through `ehsctl` once for a warm-up (200 ms, then
//! `ehsctl stop`), arms and starts it again (`start` is repeated until ehsd
//! has armed, so that the armed daemon waits for one ehsctl call at most),
//! and signals it 20 ms after it accepted the start. That ehsd was then
//! driving the valve, with a non-zero current, is checked on the node's
//! trace.
//!
//! The node runs 0.5 ms steps. A 10 kHz node loop (the default) cannot keep
//! up under the VM's emulation; with the 1 ms steps of `tests/plant.rs` the
//! node trips when any one step finds no new command (it trips in the step
//! that would end within one step of the deadline), which two
//! unsynchronised 1 kHz loops in the VM do several times a second. With
//! 0.5 ms steps it trips 2-3 ms after the last command, on time. In the VM
//! this loop takes about half a CPU and mostly runs behind its schedule,
//! its steps then back to back; the deadman is timed on the clock, so that
//! lateness only widens the tolerance below. The node is not SCHED_FIFO:
//! as a real-time thread next to ehsd's it starved the CPU's softirq
//! thread, which then delivered the CAN frames of both in bursts.
//!
//! The evidence is the node's own, on CLOCK_MONOTONIC:
//! - its record: every frame it received or sent, stamped with the time of
//!   the step that polled or sent it (wall clock from one anchor; put on
//!   CLOCK_MONOTONIC through the sensor frames, whose steps the trace rows
//!   carry too): the last command, the emergency of the tripping step, the
//!   DeadmanLatched flag of every sensor frame after it;
//! - its trace: the applied current, the node state and the lateness at
//!   every sensor tick (1 ms).
//!
//! The last valve command was polled in step k: it was not on the bus when
//! step k-1 polled, which was at most one step plus step k's lateness
//! earlier (the steps are on a fixed grid), and not before the last sensor
//! tick before step k (after a stall the node runs its steps back to back).
//! The current is zero from the start of the tripping step j. So `t(j)`
//! minus the later of those two times bounds how long the current outlived
//! the last command; it must be within the deadman plus the node's own
//! lateness at steps k and j (the tolerance of
//! `the_plant_deadman_zeroes_the_current_within_3_ms_of_the_last_command`;
//! no other VM margin, 0.05 ms for clock reads). On time it is at most the
//! deadman. The emergency frame's figures (time since the poll, by the
//! node's clock) are checked against the record and the same rule. A
//! measurement that the node's lateness leaves above 3 ms is repeated once.
//!
//! In the VM a stall of ehsd longer than about 2 ms trips the node's deadman
//! on its own (the deadman is what is under test and stays 3 ms), and ehsd
//! then faults. A try in which that happened before the signal is reset
//! and repeated, an attempt whose node had tripped before the signal is
//! repeated with fresh processes (up to `ATTEMPTS`), as the closed-loop test
//! in `tests/plant.rs` does; a spoiled attempt is reported, never counted.
//! To keep such stalls rare, the two loops (ehsd's control thread, the
//! node's) run on one CPU and everything else on the other (see `RT_CPU`),
//! and each ehsd process runs the controller once before it is measured
//! (see `energise`).

use std::cell::RefCell;
use std::fs::File;
use std::io::{Read as _, Write as _};
use std::os::unix::process::ExitStatusExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use ehs_can::embedded_can::Frame as _;
use ehs_can::{Frame, SocketCanBus};
use ehs_config::Config;
use ehs_link::{ControllerLink, controller_receive_ids, frame_view};
use ehs_plant::clock::monotonic_now;
use ehs_protocol::{FaultCode, Message, ProtocolConfig, Stream, ValveCommand, ValveMode, decode};
use ehs_vcan_tests::{VCAN0, tool};
use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde_json::Value;

/// The node's step (see the module documentation).
const NODE_STEP: Duration = Duration::from_micros(500);
/// The deadman under test, us (the protocol default; ehsd sends it as TTL).
const DEADMAN_US: u32 = 3_000;
/// Attempts per test; one spoiled by a VM stall before the signal is repeated.
const ATTEMPTS: usize = 4;
/// How long the SIGSTOP lasts.
const STOP_FOR: Duration = Duration::from_millis(100);
/// How long a resumed or restarted ehsd is watched.
const WATCH: Duration = Duration::from_millis(300);
/// Slack when a record entry is matched to a trace row (both are stamped
/// with the same step time; the record has microsecond resolution).
const MATCH_NS: u64 = 2_000;

/// The CPU of ehsd's control thread and of the node's loop, and the CPU of
/// everything else (this test, `ehsctl`, ehsd's supervisor, the node's
/// writers), on a machine that has both. Under the VM's emulation starting
/// a process is slow (an `ehsctl` call takes 80-400 ms there) and its
/// kernel work delays a loop on the same CPU by milliseconds, which trips
/// the node's deadman. With both loops on one CPU a stall of that CPU also
/// delays both alike.
const RT_CPU: usize = 1;
const OTHER_CPU: usize = 0;

/// Whether this thread may run on both [`RT_CPU`] and [`OTHER_CPU`].
fn can_pin() -> bool {
    sched_getaffinity(Pid::from_raw(0)).is_ok_and(|set| {
        set.is_set(RT_CPU).unwrap_or(false) && set.is_set(OTHER_CPU).unwrap_or(false)
    })
}

/// Moves this thread (and so the processes it starts from now on) to `cpu`.
fn pin_to(cpu: usize) {
    let mut set = CpuSet::new();
    set.set(cpu).expect("valid CPU");
    sched_setaffinity(Pid::from_raw(0), &set)
        .unwrap_or_else(|e| panic!("cannot move to CPU {cpu}: {e}"));
}

fn mono_ns() -> u64 {
    u64::try_from(monotonic_now().expect("clock").as_nanos()).expect("fits")
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// Signed difference `a - b`, ms.
fn diff_ms(a: u64, b: u64) -> f64 {
    (a as f64 - b as f64) / 1e6
}

/// A test's directory and the configuration both processes read.
struct Setup {
    dir: PathBuf,
    config: PathBuf,
    socket: PathBuf,
    cfg: ProtocolConfig,
    /// Whether the real-time loops run on their own CPU ([`RT_CPU`]).
    pinned: bool,
}

impl Setup {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("ehs-vcan-daemon-{name}"));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).expect("remove old test directory");
        }
        std::fs::create_dir_all(&dir).expect("test directory");
        let socket = dir.join("ehsd.sock");
        let config = dir.join("ehsd.toml");
        let pinned = can_pin();
        if pinned {
            pin_to(OTHER_CPU);
        }
        let cpu = if pinned {
            format!("cpu = {RT_CPU} # away from process starts (RT_CPU in tests/daemon.rs)")
        } else {
            String::new()
        };
        // ehsd reads all of it, ehs-plant its [plant] and [bus.protocol] (so
        // both use the same IDs, periods and 3 ms deadman). Everything not
        // set here is the shipped default.
        let text = format!(
            r#"# The VM (software emulation on a shared host) stalls processes for 10 to
# 100 ms and more at times. The three settings marked VM only keep ehsd from
# faulting on such a stall of the node (sensor frames late, the protocol's
# maximum is 15 sensor periods) or of its own loop, and let it arm on 5
# frames in a row (each period without a fresh frame restarts the count).
# The valve deadman under test keeps its 3 ms (and ehsd its 3 ms command
# TTL); a stall of ehsd of more than 2 ms still trips it (see
# tests/daemon.rs).

[bus]
backend = "socketcan"
interface = "{VCAN0}"

[bus.protocol]
rated_current_a = 0.010

[bus.protocol.timing]
sensor_timeout_us = 15000 # VM only
valve_deadman_us = {DEADMAN_US}

[safety]
arm_valid_frames = 5 # VM only
black_box_dir = "{blackbox}"

[realtime]
max_consecutive_overruns = 1000 # VM only
{cpu}
# The VM's kernel is not PREEMPT_RT: the start-up gate fails, arm anyway
# (flagged degraded).
on_gate_failure = "degraded"

[telemetry]
csv_path = ""

[daemon]
socket_path = "{socket}"
"#,
            blackbox = dir.join("blackbox").display(),
            socket = socket.display(),
        );
        std::fs::write(&config, text).expect("config");
        let cfg = Config::load(&config)
            .unwrap_or_else(|e| panic!("{e}"))
            .protocol();
        assert_eq!(cfg.timing.valve_deadman_us, DEADMAN_US);
        Self {
            dir,
            config,
            socket,
            cfg,
            pinned,
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn deadman_ms(&self) -> f64 {
        f64::from(self.cfg.timing.valve_deadman_us) / 1e3
    }
}

fn utf8(path: &Path) -> &str {
    path.to_str().expect("UTF-8 path")
}

/// A child process writing its stdout and stderr to a log file. Killed
/// (SIGKILL) and reaped on drop unless it was reaped before, so that no
/// path, a panic included, leaves it running.
struct Proc {
    name: String,
    child: Child,
    log: PathBuf,
    status: Option<ExitStatus>,
}

impl Proc {
    fn spawn(name: String, command: &mut Command, log: PathBuf) -> Self {
        let out = File::create(&log).expect("log file");
        let err = out.try_clone().expect("log file");
        let child = command
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {name} ({command:?}): {e}"));
        Self {
            name,
            child,
            log,
            status: None,
        }
    }

    /// Sends `signal` (the child is not reaped yet, so its PID is its own).
    fn signal(&self, signal: Signal) {
        assert!(self.status.is_none(), "{} already exited", self.name);
        let pid = Pid::from_raw(i32::try_from(self.child.id()).expect("pid fits"));
        kill(pid, signal).unwrap_or_else(|e| panic!("cannot send {signal} to {}: {e}", self.name));
    }

    fn exited(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().expect("wait");
        }
        self.status
    }

    /// Waits for the child to exit; kills it and panics after `timeout`.
    fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.exited() {
                return status;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                self.status = self.child.wait().ok();
                panic!(
                    "{} did not exit within {timeout:?}:\n{}",
                    self.name,
                    self.log_tail()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The share of one CPU the process used since it started (user and
    /// system time over its age), from /proc.
    fn cpu_share(&self) -> f64 {
        let stat =
            std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).unwrap_or_default();
        // The fields after the command name (which is in parentheses).
        let fields: Vec<&str> = stat
            .rsplit_once(')')
            .map_or("", |(_, rest)| rest)
            .split_whitespace()
            .collect();
        let field = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok());
        let uptime: Option<f64> = std::fs::read_to_string("/proc/uptime")
            .ok()
            .and_then(|u| u.split_whitespace().next()?.parse().ok());
        // Clock ticks per second: 100 on Linux (USER_HZ).
        let hz = 100.0;
        match (field(11), field(12), field(19), uptime) {
            (Some(utime), Some(stime), Some(start), Some(uptime)) => {
                (utime + stime) / hz / (uptime - start / hz).max(1e-3)
            }
            _ => f64::NAN,
        }
    }

    /// The last lines of the log, for messages.
    fn log_tail(&self) -> String {
        let mut text = String::new();
        if let Ok(mut file) = File::open(&self.log) {
            let _ = file.read_to_string(&mut text);
        }
        let lines: Vec<&str> = text.lines().collect();
        let tail = lines[lines.len().saturating_sub(30)..].join("\n");
        format!("---- {} ({}) ----\n{tail}", self.name, self.log.display())
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// One row of the node's trace (one per sensor tick, every 1 ms).
#[derive(Clone, Copy, Debug)]
struct Row {
    at_ns: u64,
    current_a: f64,
    peak_current_a: f64,
    fault: bool,
    late_ms: f64,
}

/// A frame the node received or sent, at the time of its step.
#[derive(Clone, Copy, Debug)]
struct Logged {
    at_ns: u64,
    msg: Message,
    /// The frame's alive counter.
    counter: u8,
}

/// What the node saw and did, after it stopped.
struct NodeView {
    rows: Vec<Row>,
    frames: Vec<Logged>,
    stats: Value,
    /// The share of a CPU the node used.
    cpu: f64,
}

impl NodeView {
    fn commands(&self) -> impl Iterator<Item = (u64, ValveCommand)> + '_ {
        self.counted_commands().map(|(at, c, _)| (at, c))
    }

    /// The valve commands with their alive counters.
    fn counted_commands(&self) -> impl Iterator<Item = (u64, ValveCommand, u8)> + '_ {
        self.frames.iter().filter_map(|f| match f.msg {
            Message::ValveCommand(c) => Some((f.at_ns, c, f.counter)),
            _ => None,
        })
    }
}

/// The ehs-plant process on vcan0 with its trace, record and stats.
struct Plant {
    proc: Proc,
    trace: PathBuf,
    record: PathBuf,
    stats: PathBuf,
}

impl Plant {
    fn spawn(setup: &Setup, tag: &str) -> Self {
        let trace = setup.path(&format!("{tag}-trace.csv"));
        let record = setup.path(&format!("{tag}-record.log"));
        let stats = setup.path(&format!("{tag}-stats.json"));
        let step_us = NODE_STEP.as_micros().to_string();
        let mut command = Command::new(tool("EHS_PLANT_BIN", "ehs-plant"));
        command
            .args(["--iface", VCAN0, "--step-us", &step_us])
            .args(["--config", utf8(&setup.config)])
            .args(["--trace", utf8(&trace)])
            .args(["--record", utf8(&record)])
            .args(["--stats", utf8(&stats)]);
        // The node's threads inherit the CPU of this thread at the spawn.
        if setup.pinned {
            pin_to(RT_CPU);
        }
        let proc = Proc::spawn(
            format!("ehs-plant {tag}"),
            &mut command,
            setup.path(&format!("{tag}-plant.log")),
        );
        if setup.pinned {
            pin_to(OTHER_CPU);
        }
        let plant = Self {
            proc,
            trace,
            record,
            stats,
        };
        plant.wait_for_sensor_frames(&setup.cfg);
        if setup.pinned {
            plant.move_helpers_to(OTHER_CPU);
        }
        plant
    }

    /// Moves the node's helper threads (its record and trace writers, its
    /// signal thread: all but the loop, which keeps the process's name) to
    /// `cpu`, off the real-time CPU.
    fn move_helpers_to(&self, cpu: usize) {
        let pid = self.proc.child.id();
        let tasks = std::fs::read_dir(format!("/proc/{pid}/task"))
            .unwrap_or_else(|e| panic!("threads of ehs-plant: {e}"));
        let mut set = CpuSet::new();
        set.set(cpu).expect("valid CPU");
        for task in tasks {
            let path = task.expect("task").path();
            let name = std::fs::read_to_string(path.join("comm")).unwrap_or_default();
            let tid: i32 = path
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.parse().ok())
                .expect("thread id");
            if name.trim() != "ehs-plant" {
                sched_setaffinity(Pid::from_raw(tid), &set)
                    .unwrap_or_else(|e| panic!("cannot move ehs-plant thread {name:?}: {e}"));
            }
        }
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
                "no sensor frame from ehs-plant within 10 s:\n{}",
                self.proc.log_tail()
            );
            std::thread::sleep(Duration::from_millis(1));
            link.poll(monotonic_now().expect("clock"));
        }
    }

    /// Stops the node and summarises its timing and its last deadman trips
    /// (for a spoiled attempt).
    fn diagnose(mut self, cfg: &ProtocolConfig) -> String {
        let cpu = self.proc.cpu_share();
        self.proc.signal(Signal::SIGTERM);
        let status = self.proc.wait(Duration::from_secs(20));
        if !status.success() {
            return format!("ehs-plant failed ({status}):\n{}", self.proc.log_tail());
        }
        let node = NodeView {
            stats: serde_json::from_str(&read(&self.stats)).expect("stats JSON"),
            rows: trace_rows(&self.trace),
            frames: Vec::new(),
            cpu: f64::NAN,
        };
        let node = NodeView {
            frames: record_frames(&self.record, &node.rows, cfg),
            ..node
        };
        let s = &node.stats;
        let trips: Vec<usize> = (1..node.rows.len())
            .filter(|&i| node.rows[i].fault && !node.rows[i - 1].fault)
            .collect();
        let last: Vec<String> = trips[trips.len().saturating_sub(2)..]
            .iter()
            .map(|&i| trip_context(&node, i))
            .collect();
        format!(
            "node: {:.0} % of a CPU, {} of {} steps late by more than a step, max wake-up delay \
             {} us, {} trips, command receive counters {}; {}",
            cpu * 100.0,
            s["timing"]["late_steps"],
            s["timing"]["steps"],
            s["timing"]["max_late_us"],
            trips.len(),
            s["node"]["rx"]["ValveCommand"],
            last.join("; ")
        )
    }

    /// Stops the node with SIGTERM (it then completes its outputs) and reads
    /// them; panics unless it exits successfully.
    fn stop(mut self, cfg: &ProtocolConfig) -> NodeView {
        let cpu = self.proc.cpu_share();
        self.proc.signal(Signal::SIGTERM);
        let status = self.proc.wait(Duration::from_secs(20));
        assert!(
            status.success(),
            "ehs-plant failed ({status}):\n{}",
            self.proc.log_tail()
        );
        let stats: Value = serde_json::from_str(&read(&self.stats)).expect("stats JSON");
        let rows = trace_rows(&self.trace);
        let frames = record_frames(&self.record, &rows, cfg);
        NodeView {
            rows,
            frames,
            stats,
            cpu,
        }
    }
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn trace_rows(path: &Path) -> Vec<Row> {
    let rows: Vec<Row> = read(path)
        .lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 8, "trace line {line:?}");
            let number = |i: usize| -> f64 {
                f[i].parse()
                    .unwrap_or_else(|_| panic!("field {i} of {line:?}"))
            };
            Row {
                at_ns: f[0].parse().expect("mono_ns"),
                current_a: number(4),
                peak_current_a: number(5),
                fault: f[6] == "Fault",
                late_ms: number(7) / 1e3,
            }
        })
        .collect();
    assert!(
        rows.len() > 100,
        "{} trace rows in {}",
        rows.len(),
        path.display()
    );
    rows
}

fn standard_id(frame: &Frame) -> Option<u16> {
    match frame.id() {
        ehs_can::Id::Standard(id) => Some(id.as_raw()),
        ehs_can::Id::Extended(_) => None,
    }
}

/// The index of the row nearest to `at_ns`, if within [`MATCH_NS`].
fn row_index(rows: &[Row], at_ns: u64) -> Option<usize> {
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
fn record_frames(path: &Path, rows: &[Row], cfg: &ProtocolConfig) -> Vec<Logged> {
    let entries: Vec<(u64, Frame)> = read(path)
        .lines()
        .map(|line| {
            let fields: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(fields.len(), 3, "record line {line:?}");
            let stamp = fields[0].trim_matches(|c| c == '(' || c == ')');
            let (s, us) = stamp
                .split_once('.')
                .unwrap_or_else(|| panic!("stamp in {line:?}"));
            let wall_us = s.parse::<u64>().expect("seconds") * 1_000_000
                + us.parse::<u64>().expect("microseconds");
            let frame: Frame = fields[2]
                .parse()
                .unwrap_or_else(|e| panic!("{line:?}: {e}"));
            (wall_us, frame)
        })
        .collect();
    let sensor_id = cfg.id(Stream::Sensor);
    let is_sensor = |frame: &Frame| standard_id(frame) == Some(sensor_id);
    let first_us = entries
        .iter()
        .find(|(_, f)| is_sensor(f))
        .unwrap_or_else(|| panic!("no sensor frame in {}", path.display()))
        .0;
    let offset_us = i128::from(first_us) - i128::from(rows[0].at_ns / 1000);
    let at_ns =
        |wall_us: u64| u64::try_from((i128::from(wall_us) - offset_us) * 1000).expect("after boot");
    for (wall_us, _) in entries.iter().filter(|(_, f)| is_sensor(f)) {
        let at = at_ns(*wall_us);
        assert!(
            row_index(rows, at).is_some(),
            "{}: the sensor frame at {:.3} ms matches no trace row: record and trace do not line up",
            path.display(),
            ms(at)
        );
    }
    entries
        .into_iter()
        .map(|(wall_us, frame)| {
            let (msg, counter) = decode(frame_view(&frame), cfg)
                .unwrap_or_else(|e| panic!("undecodable frame {frame} in the record: {e}"));
            Logged {
                at_ns: at_ns(wall_us),
                msg,
                counter,
            }
        })
        .collect()
}

/// ehsd on the socketcan backend, driven by `ehsctl`.
struct Ehsd {
    proc: Proc,
    socket: PathBuf,
    /// How long each `ehsctl` call took, ms.
    ctl_ms: RefCell<Vec<f64>>,
}

impl Ehsd {
    /// Starts ehsd and waits until it answers on its socket.
    fn spawn(setup: &Setup, tag: &str) -> Self {
        let mut command = Command::new(tool("EHSD_BIN", "ehsd"));
        command.args(["--config", utf8(&setup.config)]);
        let proc = Proc::spawn(
            format!("ehsd {tag}"),
            &mut command,
            setup.path(&format!("{tag}-ehsd.log")),
        );
        let mut ehsd = Self {
            proc,
            socket: setup.socket.clone(),
            ctl_ms: RefCell::new(Vec::new()),
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(status) = ehsd.proc.exited() {
                panic!(
                    "ehsd exited at start-up ({status}):\n{}",
                    ehsd.proc.log_tail()
                );
            }
            if ehsd.ctl(&["status"]).is_ok() {
                return ehsd;
            }
            assert!(
                Instant::now() < deadline,
                "ehsd did not answer on {} within 20 s:\n{}",
                ehsd.socket.display(),
                ehsd.proc.log_tail()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// `ehsctl --socket SOCKET --json ARGS`: the daemon's JSON answer, or
    /// why the command failed.
    fn ctl(&self, args: &[&str]) -> Result<Value, String> {
        let ehsctl = tool("EHSCTL_BIN", "ehsctl");
        let started = Instant::now();
        let out = Command::new(&ehsctl)
            .arg("--socket")
            .arg(&self.socket)
            .arg("--json")
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", ehsctl.display()));
        self.ctl_ms
            .borrow_mut()
            .push(started.elapsed().as_secs_f64() * 1e3);
        let stdout = String::from_utf8_lossy(&out.stdout);
        let command = format!("ehsctl {}", args.join(" "));
        if !out.status.success() {
            return Err(format!(
                "`{command}` failed ({}): {} {}",
                out.status,
                stdout.trim(),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        serde_json::from_str(stdout.trim())
            .map_err(|e| format!("`{command}` printed no JSON ({e}): {stdout}"))
    }

    fn status(&self) -> Value {
        self.ctl(&["status"])
            .unwrap_or_else(|e| panic!("{e}\n{}", self.proc.log_tail()))
    }

    /// Polls `ehsctl status` until `done`; an error if ehsd latches a fault
    /// first (in the VM: a stall) or after `timeout`.
    fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        done: impl Fn(&Value) -> bool,
    ) -> Result<Value, String> {
        let deadline = Instant::now() + timeout;
        loop {
            let status = self.status();
            if done(&status) {
                return Ok(status);
            }
            if latched(&status) {
                return Err(format!("{} while waiting for {what}", describe(&status)));
            }
            if Instant::now() > deadline {
                return Err(format!(
                    "not {what} within {timeout:?}: {}",
                    describe(&status)
                ));
            }
            // Not faster: every ehsctl is a process start, which is slow
            // under the VM's emulation and competes with the loops.
            std::thread::sleep(Duration::from_millis(25));
        }
    }

    /// `N, median M ms, max X ms` of the `ehsctl` calls so far.
    fn ctl_times(&self) -> String {
        let mut ms = self.ctl_ms.borrow().clone();
        ms.sort_by(f64::total_cmp);
        match ms.last() {
            Some(max) => format!(
                "{} calls, median {:.1} ms, max {max:.1} ms",
                ms.len(),
                ms[ms.len() / 2]
            ),
            None => "no calls".into(),
        }
    }

    /// SIGTERM, then the exit status.
    fn terminate(mut self) -> (ExitStatus, String) {
        self.proc.signal(Signal::SIGTERM);
        let status = self.proc.wait(Duration::from_secs(20));
        (status, self.proc.log_tail())
    }
}

fn state(status: &Value) -> &str {
    status["state"].as_str().unwrap_or("?")
}

fn latched(status: &Value) -> bool {
    matches!(state(status), "faulted" | "e-stopped")
}

fn current_ma(status: &Value) -> f64 {
    status["current_ma"].as_f64().unwrap_or(f64::NAN)
}

/// `faulted (E104 JointFault), 0.000 mA, max wake-up latency 812 us`.
fn describe(status: &Value) -> String {
    let fault = match &status["fault"] {
        Value::Null => String::new(),
        f => format!(" (E{} {})", f["code"], f["kind"].as_str().unwrap_or("?")),
    };
    format!(
        "{}{fault}, {:.3} mA, max wake-up latency {:.0} us",
        state(status),
        current_ma(status),
        status["wakeup_latency_us"]["max"]
            .as_f64()
            .unwrap_or(f64::NAN)
    )
}

/// Tries at driving one ehsd to running within an attempt.
const ENERGISE_TRIES: usize = 8;
/// How long the warm-up run lasts (after [`RUN_BEFORE_SIGNAL`]).
const WARM_UP: Duration = Duration::from_millis(200);
/// How long ehsd runs before it is signalled.
const RUN_BEFORE_SIGNAL: Duration = Duration::from_millis(20);

/// Starts ehs-plant and ehsd, and drives ehsd through `ehsctl` to running.
/// When ehsd faults on the way (in the VM: a stall of the node, or of ehsd,
/// which also trips the node's deadman), it is reset and tried again; the
/// attempt is spoiled (an error) after [`ENERGISE_TRIES`]. Only what follows
/// the signal is evaluated, so these earlier trips and fault resets do not
/// matter; that the node was energised by ehsd at the signal is checked on
/// its trace ([`deadman_trip`]).
fn energise(setup: &Setup, tag: &str) -> Result<(Plant, Ehsd), String> {
    let plant = Plant::spawn(setup, tag);
    let ehsd = Ehsd::spawn(setup, tag);
    let fresh = ehsd.status();
    assert_eq!(state(&fresh), "disabled", "a freshly started ehsd: {fresh}");
    // A warm-up run first: under the VM's emulation the first control
    // cycles of a new ehsd process run code the emulator has yet to
    // translate for it, and take long enough (1-2 ms) to trip the node's
    // deadman. Whatever it does to the node is not evaluated.
    let mut faults = Vec::new();
    for _ in 0..ENERGISE_TRIES {
        let warm = drive(&ehsd);
        if warm.is_ok() {
            std::thread::sleep(WARM_UP);
        }
        back_to_disabled(&ehsd);
        match warm {
            Ok(()) => break,
            Err(fault) => faults.push(format!("warm-up: {fault}")),
        }
    }
    for _ in 0..ENERGISE_TRIES {
        match drive(&ehsd) {
            Ok(()) => return Ok((plant, ehsd)),
            Err(fault) => faults.push(format!("{fault} [{}]", black_box(setup))),
        }
        back_to_disabled(&ehsd);
    }
    let ctl = ehsd.ctl_times();
    drop(ehsd);
    Err(format!(
        "{}; ehsctl {ctl}; {}",
        faults.join("; "),
        plant.diagnose(&setup.cfg)
    ))
}

/// Brings `ehsd` back to disabled: `ehsctl reset` from a latched fault,
/// `ehsctl stop` from the other states (the state may change meanwhile,
/// e.g. a fault during the stop's ramp: then the next request follows it).
fn back_to_disabled(ehsd: &Ehsd) {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut refused = None;
    loop {
        let status = ehsd.status();
        let request = match state(&status) {
            "disabled" => return,
            "stopping" => None,
            _ if latched(&status) => Some("reset"),
            _ => Some("stop"),
        };
        if let Some(request) = request {
            refused = ehsd.ctl(&[request]).err();
        }
        assert!(
            Instant::now() < deadline,
            "ehsd not back to disabled within 10 s: {} (last refusal: {refused:?})\n{}",
            describe(&ehsd.status()),
            ehsd.proc.log_tail()
        );
        std::thread::sleep(Duration::from_millis(25));
    }
}

/// What ehsd's newest black box (written on every fault) shows of the
/// periods before the fault: `state/fault, current mA, sensor age ms,
/// wake-up latency ms, exec ms` for the last few, for a spoiled try.
fn black_box(setup: &Setup) -> String {
    let dir = setup.path("blackbox");
    let newest = std::fs::read_dir(&dir).ok().and_then(|entries| {
        entries
            .filter_map(|e| e.ok())
            .filter_map(|e| Some((e.metadata().ok()?.modified().ok()?, e.path())))
            .max()
    });
    let Some((_, path)) = newest else {
        return "no black box".into();
    };
    let text = read(&path);
    let rows: Vec<&str> = text.lines().skip(1).collect();
    let field = |row: &str, i: usize| row.split(',').nth(i).unwrap_or("?").to_owned();
    let number = |row: &str, i: usize| field(row, i).parse::<f64>().unwrap_or(f64::NAN);
    let max_of = |i: usize| rows.iter().map(|r| number(r, i)).fold(0.0, f64::max) * 1e3;
    let last: Vec<String> = rows[rows.len().saturating_sub(8)..]
        .iter()
        .map(|r| {
            format!(
                "{}/{} {:.2} {:.1} {:.2} {:.2}",
                field(r, 2),
                field(r, 3),
                number(r, 8) * 1e3,
                number(r, 11) * 1e3,
                number(r, 12) * 1e3,
                number(r, 13) * 1e3
            )
        })
        .collect();
    format!(
        "black box: {} periods, max wake-up latency {:.2} ms, max exec {:.2} ms; last (state/E, \
         mA, sensor age ms, latency ms, exec ms): {}",
        rows.len(),
        max_of(12),
        max_of(13),
        last.join(" | ")
    )
}

/// `ehsctl arm`, then `ehsctl start` until ehsd has armed and accepts it
/// (so that it is armed, and exposed to a stall, for one ehsctl call at
/// most), then [`RUN_BEFORE_SIGNAL`]; the fault that stopped it on the way.
fn drive(ehsd: &Ehsd) -> Result<(), String> {
    if let Err(e) = ehsd.ctl(&["arm"]) {
        panic!("arm from disabled refused: {e}\n{}", ehsd.proc.log_tail());
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let refused = match ehsd.ctl(&["start"]) {
            Ok(_) => break,
            Err(e) => e,
        };
        if !refused.contains("refused while arming") {
            let status = ehsd.status();
            match state(&status) {
                "arming" => {}
                _ if latched(&status) => {
                    return Err(format!("{} before it ran", describe(&status)));
                }
                _ => panic!("start refused: {refused}\n{}", ehsd.proc.log_tail()),
            }
        }
        if Instant::now() > deadline {
            return Err(format!(
                "not armed within 10 s: {}",
                describe(&ehsd.status())
            ));
        }
        // Arming takes a few periods; no storm of process starts meanwhile.
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(RUN_BEFORE_SIGNAL);
    Ok(())
}

/// Prints a measurement so that it is in the run's log even when the test
/// passes (libtest shows a passing test's captured output nowhere): to the
/// captured output, and straight to standard output on a line of its own.
/// With one test thread libtest has printed `test NAME ... ` and prints the
/// outcome after the test, so that prefix is printed again after the line,
/// for the runner's parser to find `test NAME ... ok` intact.
fn report(line: &str) {
    println!("{line}");
    let thread = std::thread::current();
    let name = thread.name().unwrap_or("?");
    let mut out = std::io::stdout().lock();
    let _ = write!(out, "\n{line}\ntest {name} ... ");
    let _ = out.flush();
}

/// Runs `attempt` until it is not spoiled, at most [`ATTEMPTS`] times; each
/// attempt that is not spoiled checks (asserts) everything. A measurement
/// whose bound the node's lateness leaves above the deadman (it passes its
/// tolerance, which grows with that lateness) is repeated once for a
/// tighter one.
fn attempts(what: &str, mut attempt: impl FnMut(usize) -> Result<Trip, String>) {
    let mut spoiled = Vec::new();
    let mut loose = false;
    for n in 1..=ATTEMPTS {
        match attempt(n) {
            Ok(trip) if loose || trip.zeroed_ms() <= DEADMAN_US as f64 / 1e3 + 0.05 => return,
            Ok(trip) => {
                report(&format!(
                    "{what}: attempt {n} passed, with a bound of {:.3} ms that the node's \
                     lateness ({:.3} ms at the poll, {:.3} ms at the trip) leaves above the \
                     deadman; once more for a tighter measurement",
                    trip.zeroed_ms(),
                    trip.poll_late_ms,
                    trip.trip_late_ms
                ));
                loose = true;
            }
            Err(reason) => {
                report(&format!("{what}: attempt {n} spoiled by the VM: {reason}"));
                spoiled.push(format!("attempt {n}: {reason}"));
            }
        }
    }
    if loose {
        return;
    }
    panic!(
        "{what}: all {ATTEMPTS} attempts were spoiled (ehsd faulted, or the node's deadman had \
         tripped, before the signal):\n{}",
        spoiled.join("\n")
    );
}

/// The node's sensor ticks and the commands it received in the 5 ms
/// before the sensor tick in row `trip`: `t ms (late ms)` per tick, `t
/// mode/counter` per command, relative to that tick; and the emergencies it
/// sent meanwhile.
fn trip_context(node: &NodeView, trip: usize) -> String {
    let at = node.rows[trip].at_ns;
    let from = at.saturating_sub(5_000_000);
    let ticks: Vec<String> = node
        .rows
        .iter()
        .filter(|r| (from..=at).contains(&r.at_ns))
        .map(|r| format!("{:.3} ({:.3})", diff_ms(r.at_ns, at), r.late_ms))
        .collect();
    let mut commands = Vec::new();
    let mut emergencies = Vec::new();
    for f in node
        .frames
        .iter()
        .filter(|f| (from..=at).contains(&f.at_ns))
    {
        match f.msg {
            Message::ValveCommand(c) => commands.push(format!(
                "{:.3} {:?}/{}",
                diff_ms(f.at_ns, at),
                c.mode,
                f.counter
            )),
            Message::Emergency(e) => {
                emergencies.push(format!(
                    "{:.3} {:?} {:?}",
                    diff_ms(f.at_ns, at),
                    e.fault,
                    e.data
                ));
            }
            _ => {}
        }
    }
    format!(
        "trip: ticks {} | commands {} | emergencies {}",
        ticks.join(" "),
        commands.join(" "),
        emergencies.join(" ")
    )
}

/// The node's deadman trip after a signal to ehsd, from the node's record
/// (step times) and trace.
#[derive(Clone, Copy, Debug)]
struct Trip {
    /// The last valve command the node received before it tripped.
    last: ValveCommand,
    /// The step that polled it, and how late that step ran.
    poll_ns: u64,
    poll_late_ms: f64,
    /// The node's last sensor tick before that step (the step before it, or
    /// the one before that).
    tick_before_poll_ns: u64,
    /// The step that latched the deadman (it sent the emergency), and how
    /// late it ran.
    trip_ns: u64,
    trip_late_ms: f64,
    /// The first trace row from the tripping step on.
    trip_row: usize,
    /// The emergency frame's figures (the node's clock): time since the
    /// poll, and the lateness of the polling and the tripping steps (0.1 ms
    /// units, rounded up).
    silent_ms: f64,
    reported_late_ms: (f64, f64),
    /// The current the node applied at its last sensor tick before the
    /// signal.
    at_signal_a: f64,
    /// When the signal was sent.
    signalled_ns: u64,
}

impl Trip {
    /// From the step that polled the last command to the tripping step.
    fn polled_ms(&self) -> f64 {
        diff_ms(self.trip_ns, self.poll_ns)
    }

    /// Upper bound on how long the current outlived the last command on the
    /// bus: the command was not there yet when the step before the polling
    /// one polled. That step ran at most one step plus the polling step's
    /// lateness before it (the steps are on a fixed grid, a late step is
    /// followed by back-to-back ones), and not before the last sensor tick
    /// before the polling step.
    fn zeroed_ms(&self) -> f64 {
        let step_ns = u64::try_from(NODE_STEP.as_nanos()).expect("fits");
        let grid = self
            .poll_ns
            .saturating_sub(step_ns + (self.poll_late_ms * 1e6) as u64);
        diff_ms(self.trip_ns, grid.max(self.tick_before_poll_ns))
    }

    fn summary(&self) -> String {
        format!(
            "current zeroed at most {:.3} ms after the last command was on the bus ({:.3} ms \
             after the node polled it; emergency: {:.3} ms), node lateness {:.3} ms at the poll \
             and {:.3} ms at the trip (emergency: {:.1}, {:.1}); tripped {:.3} ms after the \
             signal; node current at the signal {:.6} A, last command {:?} {:.6} A",
            self.zeroed_ms(),
            self.polled_ms(),
            self.silent_ms,
            self.poll_late_ms,
            self.trip_late_ms,
            self.reported_late_ms.0,
            self.reported_late_ms.1,
            diff_ms(self.trip_ns, self.signalled_ns),
            self.at_signal_a,
            self.last.mode,
            self.last.current_a
        )
    }
}

/// The most frames a link poll takes (`ehs-link`).
const POLL_BOUND: usize = 64;

/// `node: 45 % of a CPU, 12 of 9000 steps late by more than a step, max
/// wake-up delay 5000 us`.
fn node_load(node: &NodeView) -> String {
    let t = &node.stats["timing"];
    format!(
        "node: {:.0} % of a CPU, {} of {} steps late by more than a step, max wake-up delay {} us",
        node.cpu * 100.0,
        t["late_steps"],
        t["steps"],
        t["max_late_us"]
    )
}

/// Whether the node receives `msg` (rather than sends it).
fn received_by_node(msg: &Message) -> bool {
    !matches!(
        msg.stream(),
        Stream::Sensor | Stream::HeartbeatJoint | Stream::EmergencyJoint | Stream::EStopJoint
    )
}

/// The lateness of the node step stamped `at_ns`: from its trace row if it
/// was a sensor tick (microseconds), else as the emergency reported it
/// (0.1 ms, rounded up).
fn step_late_ms(rows: &[Row], at_ns: u64, reported_ms: f64) -> f64 {
    row_index(rows, at_ns).map_or(reported_ms, |i| rows[i].late_ms)
}

/// Finds the trip that followed `signal` sent at `signalled_ns`. An error
/// (spoiled) if the node was not energised at that moment: its deadman had
/// tripped already (a stall of ehsd), or ehsd did not drive it yet.
fn deadman_trip(node: &NodeView, signalled_ns: u64, signal: &str) -> Result<Trip, String> {
    let rows = &node.rows;
    let before = rows
        .partition_point(|r| r.at_ns < signalled_ns)
        .checked_sub(1)
        .unwrap_or_else(|| panic!("no trace row before the {signal}"));
    let at_signal = rows[before];
    if at_signal.fault {
        let since = rows[..before]
            .iter()
            .rposition(|r| !r.fault)
            .map_or(0, |i| i + 1);
        return Err(format!(
            "the node's deadman had latched {:.3} ms before the {signal}; {}; command \
             receive counters {}",
            diff_ms(signalled_ns, rows[since].at_ns),
            trip_context(node, since),
            node.stats["node"]["rx"]["ValveCommand"]
        ));
    }
    if at_signal.current_a == 0.0 {
        return Err(format!("the node applied no current at the {signal}"));
    }
    let (trip_ns, emergency) = node
        .frames
        .iter()
        .find_map(|f| match f.msg {
            Message::Emergency(e)
                if e.fault == FaultCode::JOINT_COMMAND_TIMEOUT && f.at_ns > at_signal.at_ns =>
            {
                Some((f.at_ns, e))
            }
            _ => None,
        })
        .unwrap_or_else(|| {
            let end = rows[rows.len() - 1];
            panic!(
                "no deadman trip after the {signal}: no JOINT_COMMAND_TIMEOUT emergency, and at \
                 its last sensor tick ({:.3} ms after the signal) the node applied {} A",
                diff_ms(end.at_ns, signalled_ns),
                end.current_a
            )
        });
    let trip_row = rows.partition_point(|r| r.at_ns + MATCH_NS < trip_ns);
    let first_fault = (before + 1..rows.len()).find(|&i| rows[i].fault);
    assert_eq!(
        first_fault,
        Some(trip_row),
        "{signal}: the trace's first Fault row after the signal is not the tripping step's \
         (trip at {:.3} ms after the signal)",
        diff_ms(trip_ns, signalled_ns)
    );
    // A usable command polled in the tripping step itself would have renewed
    // the deadline: the last one is from an earlier step.
    let half_step = u64::try_from(NODE_STEP.as_nanos() / 2).expect("fits");
    let (poll_ns, last) = node
        .commands()
        .filter(|(at, _)| at + half_step < trip_ns)
        .last()
        .unwrap_or_else(|| panic!("the node received no valve command before its trip"));
    let tick_before_poll_ns = rows
        .iter()
        .rev()
        .find(|r| r.at_ns + MATCH_NS < poll_ns)
        .unwrap_or_else(|| panic!("no sensor tick before the step that polled the last command"))
        .at_ns;
    // The evidence rests on every step polling the whole queue: a poll that
    // hit its bound (64 frames, after a long stall of the node) may have
    // left the command for the next step.
    let window = tick_before_poll_ns.saturating_sub(5_000_000)..=trip_ns;
    let mut received: Vec<u64> = node
        .frames
        .iter()
        .filter(|f| window.contains(&f.at_ns) && received_by_node(&f.msg))
        .map(|f| f.at_ns)
        .collect();
    received.sort_unstable();
    let fullest = received
        .chunk_by(|a, b| b - a <= MATCH_NS)
        .map(<[u64]>::len)
        .max()
        .unwrap_or(0);
    if fullest >= POLL_BOUND {
        return Err(format!(
            "a node step near the trip received {fullest} frames (a poll at its bound of \
             {POLL_BOUND}, after a stall of the node)"
        ));
    }
    let reported_late_ms = (
        f64::from(emergency.data[2]) / 10.0,
        f64::from(emergency.data[3]) / 10.0,
    );
    Ok(Trip {
        last,
        poll_ns,
        tick_before_poll_ns,
        poll_late_ms: step_late_ms(rows, poll_ns, reported_late_ms.0),
        trip_ns,
        trip_late_ms: step_late_ms(rows, trip_ns, reported_late_ms.1),
        trip_row,
        silent_ms: f64::from(u16::from_le_bytes([emergency.data[0], emergency.data[1]])) / 1e3,
        reported_late_ms,
        at_signal_a: at_signal.current_a,
        signalled_ns,
    })
}

/// The deadman's acceptance criteria for one trip: ehsd had the valve
/// energised; the current was zero within the deadman of the last command,
/// later only by the node's own reported lateness; the deadman latched and
/// stayed latched, de-energised, to the end of the node's run.
fn check_trip(trip: &Trip, node: &NodeView, setup: &Setup, signal: &str) {
    let deadman = setup.deadman_ms();
    let step = NODE_STEP.as_secs_f64() * 1e3;
    let what = format!("{signal}: {trip:?}");
    assert_eq!(
        trip.last.mode,
        ValveMode::Active,
        "{what}: ehsd's last command was not Active"
    );
    assert!(
        trip.last.current_a != 0.0,
        "{what}: ehsd's last command carried no current"
    );
    // The node applied it until the trip (its sensor ticks in between).
    let rows = &node.rows;
    for r in rows[..trip.trip_row]
        .iter()
        .filter(|r| r.at_ns + MATCH_NS >= trip.poll_ns)
    {
        assert_eq!(
            r.current_a, trip.last.current_a,
            "{what}: the node did not apply the command it polled: {r:?}"
        );
    }

    let zeroed = trip.zeroed_ms();
    let allowed = deadman + trip.poll_late_ms + trip.trip_late_ms + 0.05;
    assert!(
        zeroed <= allowed,
        "{signal}: the current was zeroed up to {zeroed:.3} ms after ehsd's last command was on \
         the bus; allowed: the {deadman} ms deadman plus the node's lateness at the poll \
         ({:.3} ms) and at the trip ({:.3} ms)",
        trip.poll_late_ms,
        trip.trip_late_ms
    );
    let polled = trip.polled_ms();
    assert!(
        polled >= deadman - 2.0 * step - 0.05,
        "{signal}: tripped early, {polled:.3} ms after the poll"
    );
    // By the node's own clock (the emergency's data), as in tests/plant.rs.
    assert!(
        (trip.silent_ms - polled).abs() <= 0.005,
        "{signal}: the emergency reports {:.3} ms since the poll, the record {polled:.3} ms",
        trip.silent_ms
    );
    assert!(
        trip.silent_ms > deadman - 2.0 * step - 0.05
            && trip.silent_ms <= deadman - step + trip.trip_late_ms + 0.05,
        "{signal}: tripped {:.3} ms after the poll by the node's clock (tripping step {:.3} ms \
         late)",
        trip.silent_ms,
        trip.trip_late_ms
    );

    // Latched from the tripping step to the end of the run, de-energised: no
    // current at any sensor tick from then on, and none in between (the peak
    // since the previous tick) once that tick is itself past the trip.
    for (i, r) in rows.iter().enumerate().skip(trip.trip_row) {
        let since_trip = rows[i - 1].at_ns + MATCH_NS >= trip.trip_ns;
        assert!(
            r.fault && r.current_a == 0.0 && (!since_trip || r.peak_current_a == 0.0),
            "{signal}: {:.3} ms after the trip the node left the latch or carried current: {r:?}",
            diff_ms(r.at_ns, trip.trip_ns)
        );
    }
    assert!(
        rows.len() > trip.trip_row + 20,
        "{signal}: only {} sensor ticks after the trip",
        rows.len() - trip.trip_row
    );
    let resets = node
        .commands()
        .filter(|(at, c)| *at >= trip.trip_ns && c.mode == ValveMode::FaultReset)
        .count();
    assert_eq!(resets, 0, "{signal}: fault resets after the trip");
    let mut latched_frames = 0;
    for f in node.frames.iter().filter(|f| f.at_ns >= trip.trip_ns) {
        if let Message::Sensor(s) = f.msg {
            assert!(
                s.status.deadman_latched,
                "{signal}: a sensor frame {:.3} ms after the trip without DeadmanLatched",
                diff_ms(f.at_ns, trip.trip_ns)
            );
            latched_frames += 1;
        }
    }
    assert!(
        latched_frames > 0,
        "{signal}: no sensor frame after the trip"
    );
    let n = &node.stats["node"];
    assert_eq!(n["deadman_latched"], true, "{signal}: node stats {n}");
    assert_eq!(n["state"], "Fault", "{signal}: node stats {n}");
}

#[test]
fn sigkill_of_a_running_ehsd_makes_the_node_deadman_zero_the_current_within_3_ms() {
    let setup = Setup::new("sigkill");
    attempts("SIGKILL", |n| {
        let tag = format!("attempt{n}");
        let (plant, mut ehsd) = energise(&setup, &tag)?;
        let ehsd_cpu = ehsd.proc.cpu_share();
        let killed_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGKILL);
        let status = ehsd.proc.wait(Duration::from_secs(10));
        assert_eq!(status.signal(), Some(libc::SIGKILL), "ehsd exit: {status}");
        // The node trips within a few ms; let it run latched for a while.
        std::thread::sleep(Duration::from_millis(100));
        let node = plant.stop(&setup.cfg);
        let trip = deadman_trip(&node, killed_ns, "SIGKILL")
            .map_err(|e| format!("{e} [{}]", black_box(&setup)))?;
        report(&format!(
            "SIGKILL of ehsd (attempt {n}; ehsctl calls took {}; ehsd {:.0} % of a CPU; {}): {}",
            ehsd.ctl_times(),
            ehsd_cpu * 100.0,
            node_load(&node),
            trip.summary()
        ));
        check_trip(&trip, &node, &setup, "SIGKILL");
        let later = node.commands().filter(|(at, _)| *at > trip.trip_ns).count();
        assert_eq!(later, 0, "valve commands after ehsd was killed");
        Ok(trip)
    });
}

#[test]
fn sigstop_of_a_running_ehsd_for_100_ms_zeroes_the_current_and_ehsd_resumes_faulted() {
    let setup = Setup::new("sigstop");
    attempts("SIGSTOP", |n| {
        let tag = format!("attempt{n}");
        let (plant, ehsd) = energise(&setup, &tag)?;
        let stopped_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGSTOP);
        std::thread::sleep(STOP_FOR);
        let continued_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGCONT);
        // ehsd finds the gap (the node reports its deadman latched; the
        // missed deadlines are below this config's VM limit) and latches a
        // fault; it must not drive the valve again by itself.
        let resumed = ehsd
            .wait_for("faulted", Duration::from_secs(5), latched)
            .unwrap_or_else(|e| panic!("after SIGCONT: {e}\n{}", ehsd.proc.log_tail()));
        std::thread::sleep(WATCH);
        let watched = ehsd.status();
        let ctl = format!(
            "{}; ehsd {:.0} % of a CPU",
            ehsd.ctl_times(),
            ehsd.proc.cpu_share() * 100.0
        );
        let (exit, log) = ehsd.terminate();
        let node = plant.stop(&setup.cfg);
        let trip = deadman_trip(&node, stopped_ns, "SIGSTOP")
            .map_err(|e| format!("{e} [{}]", black_box(&setup)))?;
        let counted: Vec<(u64, ValveCommand, u8)> = node.counted_commands().collect();
        let last_counter = counted
            .iter()
            .rfind(|(at, _, _)| *at == trip.poll_ns)
            .map(|(_, _, counter)| *counter)
            .expect("the last command before the trip");
        let after: Vec<(u64, ValveCommand, u8)> = counted
            .into_iter()
            .filter(|(at, _, _)| *at > trip.trip_ns)
            .collect();
        // SIGSTOP may stop the control thread between computing a command and
        // sending it: that one command then goes out on SIGCONT as computed
        // before the stop (it is the very next one: the next alive counter).
        // Every command after it must be de-energising: ehsd's first cycle
        // after the gap sees the node's latched deadman (E104), or its
        // missed deadlines.
        let in_flight = after
            .first()
            .filter(|(_, c, counter)| {
                c.mode == ValveMode::Active && *counter == (last_counter + 1) & 0x0F
            })
            .copied();
        report(&format!(
            "SIGSTOP of ehsd for {:.3} ms (attempt {n}; ehsctl calls took {ctl}; {}): {}; after \
             SIGCONT ehsd {}, {:.0} ms later {}; the node received {} commands from the resumed \
             ehsd, the first {:.3} ms after SIGCONT{}",
            diff_ms(continued_ns, stopped_ns),
            node_load(&node),
            trip.summary(),
            describe(&resumed),
            WATCH.as_secs_f64() * 1e3,
            describe(&watched),
            after.len(),
            after
                .first()
                .map_or(f64::NAN, |(at, _, _)| diff_ms(*at, continued_ns)),
            in_flight.map_or(String::new(), |(_, c, counter)| format!(
                " (the first one was {:?} {:.6} A, alive counter {counter}, the one after the \
                 last before the stop ({:?} {:.6} A): in flight at the stop; the latched node \
                 ignored it)",
                c.mode, c.current_a, trip.last.mode, trip.last.current_a
            )),
        ));
        check_trip(&trip, &node, &setup, "SIGSTOP");
        assert!(
            trip.trip_ns < continued_ns,
            "the node tripped only {:.3} ms after SIGCONT",
            diff_ms(trip.trip_ns, continued_ns)
        );
        // Nothing while ehsd was stopped; then commands again, none
        // energising but the one in flight (and no fault reset: check_trip).
        for (i, (at, c, counter)) in after.iter().enumerate() {
            assert!(
                *at >= continued_ns,
                "a valve command {:.3} ms before SIGCONT, after the trip: {c:?}",
                diff_ms(continued_ns, *at)
            );
            assert!(
                (i == 0 && in_flight.is_some())
                    || (c.mode == ValveMode::Disabled && c.current_a == 0.0),
                "the resumed ehsd sent {c:?} (alive counter {counter}, the last before the stop \
                 {last_counter}) {:.3} ms after SIGCONT",
                diff_ms(*at, continued_ns)
            );
        }
        assert!(
            after.len() > 50,
            "only {} valve commands from the resumed ehsd",
            after.len()
        );
        assert!(
            latched(&watched),
            "ehsd after SIGCONT: {}",
            describe(&watched)
        );
        assert_eq!(
            watched["fault"], resumed["fault"],
            "the latched fault changed"
        );
        assert_eq!(current_ma(&watched), 0.0, "{}", describe(&watched));
        assert!(exit.success(), "ehsd on SIGTERM: {exit}\n{log}");
        Ok(trip)
    });
}

#[test]
fn a_restarted_ehsd_comes_up_disabled_and_never_energises_the_valve() {
    let setup = Setup::new("restart");
    attempts("restart", |n| {
        let tag = format!("attempt{n}");
        let (plant, mut ehsd) = energise(&setup, &tag)?;
        let killed_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGKILL);
        ehsd.proc.wait(Duration::from_secs(10));
        drop(ehsd);
        // The same configuration, so the same bus and socket path (the
        // killed daemon left its socket file behind).
        let spawned_ns = mono_ns();
        let restarted = Ehsd::spawn(&setup, &format!("{tag}-restarted"));
        let first = restarted.status();
        let up_ns = mono_ns();
        std::thread::sleep(WATCH);
        let watched = restarted.status();
        let watched_ns = mono_ns();
        let (exit, log) = restarted.terminate();
        let node = plant.stop(&setup.cfg);

        // The restart, whatever the kill's measurement: disabled, no fault,
        // no current, the control loop running; from its start to the end
        // only disabled, zero-current commands on the bus (no Active
        // command, no fault reset that would clear the node's latch).
        for status in [&first, &watched] {
            assert_eq!(state(status), "disabled", "restarted ehsd: {status}");
            assert_eq!(status["fault"], Value::Null, "restarted ehsd: {status}");
            assert_eq!(current_ma(status), 0.0, "restarted ehsd: {status}");
        }
        assert!(
            watched["cycles"].as_u64().unwrap_or(0) > first["cycles"].as_u64().unwrap_or(0),
            "the restarted control loop does not run: {first} then {watched}"
        );
        let after: Vec<(u64, ValveCommand)> =
            node.commands().filter(|(at, _)| *at > spawned_ns).collect();
        for (at, c) in &after {
            assert!(
                c.mode == ValveMode::Disabled && c.current_a == 0.0,
                "the restarted ehsd sent {c:?} {:.3} ms after it answered",
                diff_ms(*at, up_ns)
            );
        }
        let watched_commands = after
            .iter()
            .filter(|(at, _)| (up_ns..=watched_ns).contains(at))
            .count();
        let watch_ms = diff_ms(watched_ns, up_ns);
        assert!(
            watched_commands as f64 >= 0.5 * watch_ms,
            "only {watched_commands} valve commands in {watch_ms:.0} ms: is the restarted ehsd \
             on the bus?"
        );
        assert!(exit.success(), "ehsd on SIGTERM: {exit}\n{log}");

        // The kill itself, and the latch to the end.
        let trip = deadman_trip(&node, killed_ns, "SIGKILL")
            .map_err(|e| format!("{e} [{}]", black_box(&setup)))?;
        report(&format!(
            "restart (attempt {n}; {}): the killed ehsd: {}; the restarted ehsd answered {:.3} ms \
             after the kill: {}, {watch_ms:.0} ms later {} ({} cycles); the node received {} \
             commands from it, {watched_commands} in those {watch_ms:.0} ms, all Disabled with \
             0 A",
            node_load(&node),
            trip.summary(),
            diff_ms(up_ns, killed_ns),
            describe(&first),
            describe(&watched),
            watched["cycles"],
            after.len(),
        ));
        check_trip(&trip, &node, &setup, "SIGKILL");
        Ok(trip)
    });
}
