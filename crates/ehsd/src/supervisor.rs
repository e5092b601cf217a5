//! The supervisor (not real-time): starts the control thread, forwards operator
//! commands, reloads the configuration, drains telemetry into logs, histograms, CSV and
//! the black box, feeds the systemd watchdog only while the control thread's heartbeat
//! advances, and stops cleanly on SIGTERM/SIGINT.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use ehs_config::Config;
use ehs_link::ControllerLink;
use ehs_rt::{
    ArmDecision, LatencySummary, MonotonicClock, SampleRecorder, StartupReport, sample_channel,
};
use ehs_trajectory::Trajectory;
use rtrb::{Consumer, Producer, RingBuffer};
use serde::Serialize;
use tracing::{error, info, warn};

use std::sync::Mutex;
use std::sync::mpsc::Receiver;

use ehs_ctl::{FaultInfo, Request, Response, Server, Status, TelemetryLine};

use crate::backend::{self, DaemonBus};
use crate::control_socket::{Pending, SocketHandler};
use crate::core::{Command, Core, CoreConfig, SharedTrajectory};
use crate::plots::History;
use crate::rt::{self, Channels, Clocks, Reply, SafetyUpdate, Shared, Update};
use crate::telemetry::{CycleRecord, StateCode};

/// How long the supervisor waits for the control thread to reach a state, s.
const STATE_WAIT_S: f64 = 5.0;
/// Supervisor loop period.
const TICK: Duration = Duration::from_millis(10);

/// The control thread's heartbeat standing still this long ends the daemon (the VM this
/// was developed on stalls everything for up to ~30 ms at times).
const HEARTBEAT_STALL: Duration = Duration::from_millis(500);

/// The latency figures of a run, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Maximum.
    pub max: f64,
}

impl From<LatencySummary> for Percentiles {
    fn from(s: LatencySummary) -> Self {
        Self {
            p50: s.p50_us,
            p99: s.p99_us,
            p999: s.p999_us,
            max: s.max_us,
        }
    }
}

/// One fault as the summary lists it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultEntry {
    /// Time since start, s.
    pub t_s: f64,
    /// Fault code.
    pub code: u16,
    /// The state it latched.
    pub state: String,
}

/// The `--summary` document.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// RMS of (true angle - reference) while running after the blend and the first
    /// second of the trajectory, deg (`null` without a true angle, i.e. on a real joint:
    /// then the measured angle against the reference one dead time earlier).
    pub rmse_deg: Option<f64>,
    /// Peak |error| over the same window, deg.
    pub max_abs_err_deg: Option<f64>,
    /// Control periods run.
    pub cycles: u64,
    /// Periods that overran their deadline.
    pub overruns: u64,
    /// Deadlines skipped in total (an overrun skips one or more).
    pub missed_deadlines: u64,
    /// The longest run of consecutive missed deadlines.
    pub worst_consecutive_missed: u32,
    /// The configured dead time the predictor compensates, s.
    pub dead_time_s: f64,
    /// Wake-up latency, µs.
    pub wakeup_latency_us: Percentiles,
    /// Execution time per period, µs.
    pub exec_time_us: Percentiles,
    /// Faults latched during the run.
    pub faults: Vec<FaultEntry>,
    /// State when the daemon stopped.
    pub final_state: String,
    /// The start-up gate failed and the run was flagged degraded.
    pub degraded: bool,
    /// Telemetry records the supervisor could not keep up with.
    pub telemetry_dropped: u64,
}

/// Options from the command line.
pub struct RunOptions {
    /// The configuration file (for reloads).
    pub config_path: PathBuf,
    /// Run the configured trajectory this long, then stop and exit.
    pub duration_s: Option<f64>,
    /// Print a live status line on the terminal.
    pub live: bool,
    /// Keep a history of the run for plots.
    pub keep_history: bool,
}

struct Rings {
    commands: Producer<(u64, Command)>,
    replies: Consumer<Reply>,
    updates: Producer<Update>,
    retired: Consumer<Update>,
    telemetry: Consumer<CycleRecord>,
    samples: SampleRecorder,
}

/// Error accumulation for the summary.
#[derive(Default)]
struct Tracking {
    sum_sq: f64,
    peak: f64,
    n: u64,
}

impl Tracking {
    fn add(&mut self, e_rad: f64) {
        if e_rad.is_finite() {
            self.sum_sq += e_rad * e_rad;
            self.peak = self.peak.max(e_rad.abs());
            self.n += 1;
        }
    }

    fn rms_deg(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt().to_degrees())
    }

    fn peak_deg(&self) -> Option<f64> {
        (self.n > 0).then(|| self.peak.to_degrees())
    }
}

/// The running daemon, seen from the supervisor.
pub struct Daemon {
    config: Config,
    options: RunOptions,
    shared: Arc<Shared>,
    rings: Rings,
    thread: Option<std::thread::JoinHandle<Result<rt::Exit<DaemonBus>, String>>>,
    trajectory: SharedTrajectory,
    seq: u64,
    black_box: VecDeque<CycleRecord>,
    csv: Option<BufWriter<File>>,
    last: CycleRecord,
    tracking: Tracking,
    running_since_s: Option<f64>,
    faults: Vec<FaultEntry>,
    degraded: bool,
    last_heartbeat: u64,
    heartbeat_seen: Instant,
    started: Instant,
    requests: Receiver<Pending>,
    snapshot: Arc<Mutex<Option<TelemetryLine>>>,
    server_stop: Arc<AtomicBool>,
    server: Option<std::thread::JoinHandle<()>>,
    last_reload: Option<String>,
    /// Set when the control thread hands back a safety update: whether it applied it.
    safety_applied: Option<bool>,
    history: Option<History>,
}

fn build_trajectory(config: &Config) -> Result<SharedTrajectory> {
    let t = config
        .reference
        .trajectory
        .build(&config.reference)
        .context("cannot build the [reference] trajectory")?;
    let shared: Arc<dyn Trajectory> = Arc::from(t);
    Ok(SharedTrajectory(shared))
}

impl Daemon {
    /// Opens the backend, starts the control thread and waits for its start-up report.
    pub fn start(config: Config, options: RunOptions) -> Result<Self> {
        let protocol = config.protocol();
        let keep_history = options.keep_history;
        let trajectory = build_trajectory(&config)?;
        let period_s = config.controller.period_s;
        let (bus, control_clock) = backend::open(&config)?;
        let link = ControllerLink::new(bus, &protocol)
            .map_err(|e| anyhow::anyhow!("[bus] protocol: {e}"))?;
        let shared = Arc::new(Shared::default());
        let core = Core::new(
            link,
            CoreConfig {
                period_s,
                plant: config.plant.clone(),
                controller: config.controller.clone(),
                limits: config.limits.si(),
                safety: config.safety.clone(),
                blend_s: config.reference.blend_s,
            },
            trajectory.clone(),
            config.realtime.max_consecutive_overruns,
            shared.estop.clone(),
        );
        let (commands, commands_rx) = RingBuffer::new(64);
        let (replies_tx, replies) = RingBuffer::new(64);
        let (updates, updates_rx) = RingBuffer::new(8);
        let (retired_tx, retired) = RingBuffer::new(8);
        let (telemetry_tx, telemetry) = RingBuffer::new(config.telemetry.ring_capacity);
        let (sink, samples) = sample_channel(config.telemetry.ring_capacity)?;
        let channels = Channels {
            commands: commands_rx,
            replies: replies_tx,
            updates: updates_rx,
            retired: retired_tx,
            telemetry: telemetry_tx,
            samples: sink,
        };
        let (report_tx, report_rx) = std::sync::mpsc::channel::<(StartupReport, ArmDecision)>();
        let rt_config = config.realtime.clone();
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("ehsd-control".into())
            .stack_size(4 << 20)
            .spawn(move || {
                let mut core = core;
                let report = StartupReport::collect(ehs_rt::apply_current_thread(&rt_config));
                let decision = report.gate().decision(rt_config.on_gate_failure);
                core.set_arm_allowed(decision != ArmDecision::Refuse);
                let _ = report_tx.send((report, decision));
                let clocks = Clocks {
                    wall: MonotonicClock,
                    control: control_clock,
                };
                rt::run(core, clocks, &rt_config, channels, &thread_shared)
                    .map_err(|e| e.to_string())
            })
            .context("cannot start the control thread")?;
        let (report, decision) = report_rx
            .recv_timeout(Duration::from_secs(10))
            .context("the control thread did not report its start-up")?;
        info!("start-up report:\n{report}");
        let degraded = match decision {
            ArmDecision::Arm => false,
            ArmDecision::ArmDegraded => {
                warn!("start-up gate failed: running DEGRADED (on_gate_failure = \"degraded\")");
                true
            }
            ArmDecision::Refuse => {
                error!("start-up gate failed: arming is refused (on_gate_failure = \"refuse\")");
                false
            }
        };
        let csv = match config.telemetry.csv_path.as_str() {
            "" => None,
            path => Some(open_csv(Path::new(path))?),
        };
        let black_box = VecDeque::with_capacity(config.safety.black_box_cycles as usize);
        let snapshot = Arc::new(Mutex::new(None));
        let (handler, requests) = SocketHandler::new(shared.estop.clone(), snapshot.clone());
        let group = Some(config.daemon.socket_group.clone()).filter(|g| !g.is_empty());
        let server = Server::bind(
            &config.daemon.socket_path,
            ehs_ctl::DEFAULT_SOCKET_MODE,
            group,
        )
        .context("cannot open the control socket")?;
        info!(path = %config.daemon.socket_path, "control socket ready");
        let server_stop = Arc::new(AtomicBool::new(false));
        let stop_flag = server_stop.clone();
        let server = std::thread::Builder::new()
            .name("ehsd-socket".into())
            .spawn(move || {
                if let Err(e) = server.serve(handler, &stop_flag) {
                    error!("control socket failed: {e}");
                }
            })
            .context("cannot start the control socket thread")?;
        Ok(Self {
            config,
            options,
            shared,
            rings: Rings {
                commands,
                replies,
                updates,
                retired,
                telemetry,
                samples,
            },
            thread: Some(thread),
            trajectory,
            seq: 0,
            black_box,
            csv,
            last: CycleRecord::default(),
            tracking: Tracking::default(),
            running_since_s: None,
            faults: Vec::new(),
            degraded,
            last_heartbeat: 0,
            heartbeat_seen: Instant::now(),
            started: Instant::now(),
            requests,
            snapshot,
            server_stop,
            server: Some(server),
            last_reload: None,
            safety_applied: None,
            history: keep_history.then(History::new),
        })
    }

    /// Answers one socket request (on the supervisor thread).
    fn answer(&mut self, req: Request) -> Response {
        let done = |r: Result<()>, what: &str| match r {
            Ok(()) => Response::message(what),
            Err(e) => Response::error(format!("{e:#}")),
        };
        match req {
            Request::Status => Response::status(self.status()),
            Request::Arm => done(
                self.command(Command::Arm),
                "arming: counting valid sensor frames",
            ),
            Request::Stop => done(self.command(Command::Stop), "stopping"),
            Request::Reset => done(
                self.command(Command::Reset),
                "reset: disabled, de-energised",
            ),
            Request::Estop => done(self.command(Command::EStop), "e-stop requested"),
            Request::Reload => {
                let r = self.reload();
                done(r, "configuration reloaded")
            }
            Request::Start { trajectory } => {
                if let Some(name) = trajectory
                    && let Err(e) = self.select_trajectory(&name)
                {
                    return Response::error(format!("{e:#}"));
                }
                done(self.command(Command::Start), "running")
            }
            Request::Trajectory { name } => {
                let r = self.select_trajectory(&name);
                done(r, "trajectory selected for the next start")
            }
            Request::Telemetry { .. } => Response::error("telemetry is streamed by the server"),
        }
    }

    /// Selects the trajectory of the next start (refused while driving the valve).
    fn select_trajectory(&mut self, name: &str) -> Result<()> {
        if matches!(
            self.state(),
            StateCode::Running | StateCode::Holding | StateCode::Stopping
        ) {
            bail!(
                "cannot change the trajectory while {}: stop first",
                self.state().name()
            );
        }
        let mut reference = self.config.reference.clone();
        reference.trajectory = name
            .parse()
            .with_context(|| format!("trajectory '{name}'"))?;
        let mut config = self.config.clone();
        config.reference = reference;
        let t = build_trajectory(&config)?;
        self.trajectory = t.clone();
        self.push_update(Update::Trajectory(t))?;
        self.config = config;
        Ok(())
    }

    fn status(&self) -> Status {
        let r = &self.last;
        let fault = ehs_safety::FaultKind::ALL
            .iter()
            .find(|k| r.fault_code != 0 && k.code() == r.fault_code)
            .map(|k| FaultInfo {
                code: k.code(),
                kind: format!("{k:?}"),
                category: match k.category() {
                    ehs_safety::StopCategory::Cat0 => 0,
                    ehs_safety::StopCategory::Cat1 => 1,
                },
                reason: k.reason().into(),
                value: None,
            });
        let summary = |s: LatencySummary| ehs_ctl::Summary {
            p50: s.p50_us,
            p99: s.p99_us,
            p999: s.p999_us,
            max: s.max_us,
        };
        Status {
            state: r.state.name().into(),
            fault,
            degraded: self.degraded,
            uptime_s: self.started.elapsed().as_secs_f64(),
            cycles: r.cycle,
            overruns: u64::from(r.overruns),
            trajectory: self.config.reference.trajectory.to_string(),
            config_path: self.options.config_path.display().to_string(),
            last_reload: self.last_reload.clone(),
            wakeup_latency_us: summary(self.rings.samples.latency()),
            exec_time_us: summary(self.rings.samples.exec_time()),
            theta_deg: r.theta_meas_rad.to_degrees(),
            ref_deg: r.ref_rad.to_degrees(),
            current_ma: r.current_a * 1e3,
        }
    }

    /// The run's history, if `keep_history` was asked for.
    pub fn history(&self) -> Option<&History> {
        self.history.as_ref()
    }

    /// The shared status (heartbeat, state, e-stop flag).
    pub fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    /// The state of the last period.
    pub fn state(&self) -> StateCode {
        StateCode::from_raw(self.shared.state.load(Ordering::Acquire))
    }

    /// Sends a command to the control thread and waits for its reply.
    pub fn command(&mut self, command: Command) -> Result<()> {
        if command == Command::EStop {
            self.shared.estop.store(true, Ordering::Release);
            return Ok(());
        }
        self.seq += 1;
        let seq = self.seq;
        if self.rings.commands.push((seq, command)).is_err() {
            bail!("the control thread is not taking commands");
        }
        let reply = self.pump_until(1.0, |d| {
            std::iter::from_fn(|| d.rings.replies.pop().ok()).find(|r| r.seq == seq)
        })?;
        match reply {
            Some(reply) => reply.result.map_err(|r| anyhow::anyhow!("{r}")),
            None => bail!("no reply from the control thread within 1 s"),
        }
    }

    /// Pumps the rings every millisecond until `done` gives a value, or `wait_s` passes
    /// (`None`).
    fn pump_until<T>(
        &mut self,
        wait_s: f64,
        mut done: impl FnMut(&mut Self) -> Option<T>,
    ) -> Result<Option<T>> {
        let deadline = Instant::now() + Duration::from_secs_f64(wait_s);
        while Instant::now() < deadline {
            self.pump()?;
            if let Some(value) = done(self) {
                return Ok(Some(value));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(None)
    }

    /// Waits until the control thread reports `want`.
    pub fn wait_for(&mut self, want: StateCode) -> Result<()> {
        if self
            .pump_until(STATE_WAIT_S, |d| (d.state() == want).then_some(()))?
            .is_some()
        {
            return Ok(());
        }
        bail!(
            "timed out waiting for {} (state {})",
            want.name(),
            self.state().name()
        )
    }

    /// Reloads the configuration file: invalid files and changes that are unsafe while
    /// the joint is armed are rejected and the running configuration stays.
    pub fn reload(&mut self) -> Result<()> {
        let new = Config::load(&self.options.config_path)?;
        let armed = !matches!(
            self.state(),
            StateCode::Disabled | StateCode::Faulted | StateCode::EStopped
        );
        let needs_restart = new.realtime != self.config.realtime
            || new.bus != self.config.bus
            || new.plant != self.config.plant
            || new.controller.kind != self.config.controller.kind
            || new.controller.period_s != self.config.controller.period_s;
        if needs_restart {
            bail!(
                "reload refused: [plant], [bus], [realtime], the control law and the period need a restart of ehsd"
            );
        }
        let safety_changed = new.limits != self.config.limits || new.safety != self.config.safety;
        if armed && safety_changed {
            bail!(
                "reload refused while {}: [limits] and [safety] change only when disabled",
                self.state().name()
            );
        }
        if safety_changed {
            // First, so that a refusal (armed meanwhile) leaves everything as it was.
            self.push_update(Update::Safety(Box::new(SafetyUpdate {
                limits: new.limits.si(),
                safety: new.safety.clone(),
                applied: false,
            })))?;
            if !self.wait_for_safety_update()? {
                bail!(
                    "reload refused: the joint was armed before the new [limits] and [safety] \
                     could be applied"
                );
            }
        }
        if new.controller != self.config.controller {
            self.push_update(Update::Retune(Box::new(new.controller.clone())))?;
        }
        if new.reference != self.config.reference {
            let t = build_trajectory(&new)?;
            self.trajectory = t.clone();
            self.push_update(Update::Trajectory(t))?;
        }
        info!(path = %self.options.config_path.display(), "configuration reloaded");
        self.config = new;
        self.last_reload = Some(format!(
            "{:.3} s after start",
            self.started.elapsed().as_secs_f64()
        ));
        Ok(())
    }

    /// Pumps until the control thread hands a [`Update::Safety`] back: whether it was
    /// applied.
    fn wait_for_safety_update(&mut self) -> Result<bool> {
        self.pump_until(STATE_WAIT_S, |d| d.safety_applied.take())?
            .context("the control thread did not take the new [limits] and [safety]")
    }

    fn push_update(&mut self, update: Update) -> Result<()> {
        self.rings
            .updates
            .push(update)
            .map_err(|_| anyhow::anyhow!("the control thread is not taking updates"))
    }

    /// Drains the rings once: telemetry, freed updates, latency samples, watchdog.
    pub fn pump(&mut self) -> Result<()> {
        while let Ok(r) = self.rings.telemetry.pop() {
            self.on_record(r)?;
        }
        if let Ok(mut snapshot) = self.snapshot.lock() {
            let r = &self.last;
            *snapshot = Some(TelemetryLine {
                t_s: r.t_s,
                state: r.state.name().into(),
                theta_deg: r.theta_meas_rad.to_degrees(),
                ref_deg: r.ref_rad.to_degrees(),
                current_ma: r.current_a * 1e3,
                pl_mpa: r.pl_pa * 1e-6,
                latency_us: r.latency_s * 1e6,
                exec_us: r.exec_s * 1e6,
            });
        }
        while let Ok(old) = self.rings.retired.pop() {
            if let Update::Safety(u) = &old {
                self.safety_applied = Some(u.applied);
            }
            if let Update::Trajectory(t) = &old
                && !Arc::ptr_eq(&t.0, &self.trajectory.0)
            {
                info!("trajectory replaced (takes effect at the next start)");
            }
            drop(old);
        }
        self.rings.samples.drain();
        let heartbeat = self.shared.heartbeat.load(Ordering::Acquire);
        if heartbeat != self.last_heartbeat {
            self.last_heartbeat = heartbeat;
            self.heartbeat_seen = Instant::now();
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
        } else if self.heartbeat_seen.elapsed() > HEARTBEAT_STALL {
            // The valve node's deadman has zeroed the current long ago; end the process
            // (its CAN socket closes) so that systemd restarts it, disabled.
            bail!(
                "the control thread stalled: no heartbeat for {} ms",
                self.heartbeat_seen.elapsed().as_millis()
            );
        }
        if let Some(thread) = &self.thread
            && thread.is_finished()
        {
            bail!("the control thread stopped unexpectedly");
        }
        Ok(())
    }

    fn on_record(&mut self, r: CycleRecord) -> Result<()> {
        // The last `black_box_cycles` records (a reload may change the count).
        let keep = (self.config.safety.black_box_cycles as usize).max(1);
        while self.black_box.len() >= keep {
            self.black_box.pop_front();
        }
        self.black_box.push_back(r);
        if let Some(h) = self.history.as_mut() {
            h.push(&r);
        }
        if r.state != self.last.state {
            match r.state {
                StateCode::Faulted | StateCode::EStopped => {
                    let kind = ehs_safety::FaultKind::ALL
                        .iter()
                        .find(|k| k.code() == r.fault_code);
                    let reason = kind.map_or("unknown fault", |k| k.reason());
                    error!(
                        code = r.fault_code,
                        state = r.state.name(),
                        "E{} {reason}",
                        r.fault_code
                    );
                    self.faults.push(FaultEntry {
                        t_s: r.t_s,
                        code: r.fault_code,
                        state: r.state.name().into(),
                    });
                    self.write_black_box(&r);
                }
                s => info!(state = s.name(), "state"),
            }
            self.running_since_s = (r.state == StateCode::Running).then_some(r.t_s);
        }
        if let Some(since) = self.running_since_s
            && r.state == StateCode::Running
            && r.t_s - since >= self.config.reference.blend_s.max(1.0)
        {
            let e = if r.theta_true_rad.is_finite() {
                r.theta_true_rad - r.ref_rad
            } else {
                f64::NAN
            };
            self.tracking.add(e);
        }
        if let Some(csv) = self.csv.as_mut() {
            writeln!(csv, "{}", r.csv_row()).context("cannot write the telemetry CSV")?;
        }
        self.last = r;
        Ok(())
    }

    fn write_black_box(&self, trigger: &CycleRecord) {
        let dir = Path::new(&self.config.safety.black_box_dir);
        let path = dir.join(format!(
            "blackbox-{:.3}-E{}.csv",
            trigger.t_s, trigger.fault_code
        ));
        let result = std::fs::create_dir_all(dir).and_then(|()| {
            let mut w = BufWriter::new(File::create(&path)?);
            writeln!(w, "{}", CycleRecord::CSV_HEADER)?;
            for r in &self.black_box {
                writeln!(w, "{}", r.csv_row())?;
            }
            w.flush()
        });
        match result {
            Ok(()) => info!(path = %path.display(), "black box written"),
            Err(e) => error!(path = %path.display(), "cannot write the black box: {e}"),
        }
    }

    /// A one-line status for the terminal and the systemd status.
    pub fn status_line(&self) -> String {
        let r = &self.last;
        format!(
            "{:<9} t {:7.2} s  angle {:7.2} deg  ref {:7.2} deg  current {:6.2} mA  latency {:5.1} us{}",
            r.state.name(),
            r.t_s,
            r.theta_meas_rad.to_degrees(),
            r.ref_rad.to_degrees(),
            r.current_a * 1e3,
            r.latency_s * 1e6,
            if self.degraded { "  DEGRADED" } else { "" }
        )
    }

    /// Runs until `stop` is set or the duration has passed, then stops cleanly.
    pub fn run(&mut self, stop: &AtomicBool, reload: &AtomicBool) -> Result<Summary> {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
        if let Some(duration) = self.options.duration_s {
            self.wait_for_sensor()?;
            self.command(Command::Arm)?;
            self.wait_for(StateCode::Armed)?;
            self.command(Command::Start)?;
            info!(duration_s = duration, "running the configured trajectory");
        }
        let run_started = Instant::now();
        let mut last_status = Instant::now();
        loop {
            std::thread::sleep(TICK);
            self.pump()?;
            while let Ok((req, reply)) = self.requests.try_recv() {
                let answer = self.answer(req);
                let _ = reply.send(answer);
            }
            if reload.swap(false, Ordering::AcqRel)
                && let Err(e) = self.reload()
            {
                error!("{e:#}");
            }
            if last_status.elapsed().as_secs_f64() >= self.config.telemetry.log_interval_s {
                last_status = Instant::now();
                let line = self.status_line();
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&line)]);
                if self.options.live {
                    eprint!("\r\x1b[2K{line}");
                } else {
                    info!("{line}");
                }
            }
            let done = self
                .options
                .duration_s
                .is_some_and(|d| run_started.elapsed().as_secs_f64() >= d);
            if done || stop.load(Ordering::Acquire) {
                break;
            }
        }
        if self.options.live {
            eprintln!();
        }
        self.shutdown()
    }

    fn wait_for_sensor(&mut self) -> Result<()> {
        let fresh = |d: &mut Self| {
            let r = &d.last;
            (r.cycle > 0 && r.theta_meas_rad.is_finite() && r.sensor_age_s < 0.01).then_some(())
        };
        self.pump_until(STATE_WAIT_S, fresh)?
            .with_context(|| format!("no sensor frames from the joint within {STATE_WAIT_S} s"))
    }

    /// Controlled stop (valve ramped to zero), then ends the control thread.
    pub fn shutdown(&mut self) -> Result<Summary> {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
        if matches!(self.state(), StateCode::Running | StateCode::Holding) {
            self.command(Command::Stop)?;
        }
        if !matches!(self.state(), StateCode::Faulted | StateCode::EStopped) {
            let _ = self.command(Command::Stop);
            self.wait_for(StateCode::Disabled)?;
        }
        self.pump()?;
        let final_state = self.state();
        self.shared.stop.store(true, Ordering::Release);
        self.server_stop.store(true, Ordering::Release);
        if let Some(server) = self.server.take() {
            let _ = server.join();
        }
        let exit = match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(Ok(exit))) => exit,
            Some(Ok(Err(e))) => bail!("the control thread failed: {e}"),
            Some(Err(_)) => bail!("the control thread panicked"),
            None => bail!("the control thread is gone"),
        };
        while let Ok(r) = self.rings.telemetry.pop() {
            self.on_record(r)?;
        }
        self.rings.samples.drain();
        if let Some(csv) = self.csv.as_mut() {
            csv.flush().context("cannot write the telemetry CSV")?;
        }
        info!(
            uptime_s = self.started.elapsed().as_secs_f64(),
            "stopped; valve de-energised"
        );
        Ok(Summary {
            rmse_deg: self.tracking.rms_deg(),
            max_abs_err_deg: self.tracking.peak_deg(),
            cycles: exit.counters.cycles,
            overruns: exit.counters.overruns,
            missed_deadlines: exit.counters.missed_deadlines,
            worst_consecutive_missed: exit.counters.worst_consecutive_missed,
            dead_time_s: self.config.plant.dead_time_s,
            wakeup_latency_us: self.rings.samples.latency().into(),
            exec_time_us: self.rings.samples.exec_time().into(),
            faults: self.faults.clone(),
            final_state: final_state.name().into(),
            degraded: self.degraded,
            telemetry_dropped: self.shared.telemetry_dropped.load(Ordering::Relaxed),
        })
    }
}

fn open_csv(path: &Path) -> Result<BufWriter<File>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(file);
    writeln!(w, "{}", CycleRecord::CSV_HEADER)?;
    Ok(w)
}
