//! The supervisor (not real-time): starts the daemon's threads (`startup`), forwards
//! operator commands, reloads the configuration, drains telemetry into logs, histograms
//! and the run's record (CSV, black box, plots: `records`), feeds the systemd watchdog
//! only while the control thread's heartbeat advances, and stops cleanly on
//! SIGTERM/SIGINT with the run's summary (`summary`).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use ehs_config::Config;
use ehs_ctl::{Request, Response};
use ehs_trajectory::{CsvPath, Trajectory, TrajectorySpec};
use tracing::{error, info};

use crate::core::{Command, SharedTrajectory};
use crate::plots::History;
use crate::records::RunRecord;
use crate::rt::{self, Ends, SafetyUpdate, Shared, Update};
use crate::startup::{self, ControlThread, SocketThread};
use crate::summary::Summary;
use crate::telemetry::StateCode;

mod status;

/// How long the supervisor waits for the control thread to reach a state, s.
const STATE_WAIT_S: f64 = 5.0;
/// Supervisor loop period.
const TICK: Duration = Duration::from_millis(10);

/// The control thread's heartbeat standing still this long ends the daemon (the VM this
/// was developed on stalls everything for up to ~30 ms at times).
const HEARTBEAT_STALL: Duration = Duration::from_millis(500);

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

/// The running daemon, seen from the supervisor.
pub struct Daemon {
    config: Config,
    options: RunOptions,
    shared: Arc<Shared>,
    rings: Ends,
    thread: Option<ControlThread>,
    trajectory: SharedTrajectory,
    seq: u64,
    records: RunRecord,
    degraded: bool,
    last_heartbeat: u64,
    heartbeat_seen: Instant,
    started: Instant,
    socket: SocketThread,
    last_reload: Option<String>,
    /// The uploaded trajectory in use, as its client named it (status shows it).
    uploaded: Option<String>,
    /// Set when the control thread hands back a safety update: whether it applied it.
    safety_applied: Option<bool>,
}

/// The configured trajectory, refused if it demands more than `[limits]` allow (a CSV
/// file's speed or angle, the excitation's angle band).
fn build_trajectory(config: &Config) -> Result<SharedTrajectory> {
    let limits = ehs_plant::controller::path_limits(config);
    let t = config
        .reference
        .trajectory
        .build_within(&config.reference, &limits)
        .context("cannot build the [reference] trajectory")?;
    let shared: Arc<dyn Trajectory> = Arc::from(t);
    Ok(SharedTrajectory(shared))
}

impl Daemon {
    /// Opens the backend, starts the control thread and waits for its start-up report,
    /// then opens the control socket.
    pub fn start(config: Config, options: RunOptions) -> Result<Self> {
        let trajectory = build_trajectory(&config)?;
        let shared = Arc::new(Shared::default());
        let (core, control_clock) = startup::control_core(&config, &trajectory, &shared)?;
        let (channels, rings) = rt::rings(64, 8, config.telemetry.ring_capacity)?;
        let (thread, degraded) =
            startup::spawn_control(core, control_clock, &config, channels, &shared)?;
        let records = RunRecord::new(&config, options.keep_history)?;
        let socket = startup::serve_socket(&config, &shared)?;
        Ok(Self {
            config,
            options,
            shared,
            rings,
            thread: Some(thread),
            trajectory,
            seq: 0,
            records,
            degraded,
            last_heartbeat: 0,
            heartbeat_seen: Instant::now(),
            started: Instant::now(),
            socket,
            last_reload: None,
            uploaded: None,
            safety_applied: None,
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
            Request::UploadTrajectory { name, csv } => {
                let r = self.upload_trajectory(&name, &csv);
                done(r, "trajectory uploaded: selected for the next start")
            }
            Request::Telemetry { .. } => Response::error("telemetry is streamed by the server"),
        }
    }

    /// Refuses to change the trajectory while driving the valve.
    fn may_change_trajectory(&self) -> Result<()> {
        if matches!(
            self.state(),
            StateCode::Running | StateCode::Holding | StateCode::Stopping
        ) {
            bail!(
                "cannot change the trajectory while {}: stop first",
                self.state().name()
            );
        }
        Ok(())
    }

    /// Selects the built-in trajectory `name` for the next start. A file name is
    /// refused: the daemon opens no file a client names (uploads carry the samples).
    fn select_trajectory(&mut self, name: &str) -> Result<()> {
        self.may_change_trajectory()?;
        let mut reference = self.config.reference.clone();
        reference.trajectory = name
            .parse()
            .with_context(|| format!("trajectory '{name}'"))?;
        if let TrajectorySpec::Csv(_) = reference.trajectory {
            bail!("trajectory '{name}' is a file: ehsd opens no file a client names");
        }
        let mut config = self.config.clone();
        config.reference = reference;
        let t = build_trajectory(&config)?;
        self.trajectory = t.clone();
        self.push_update(Update::Trajectory(t))?;
        self.config = config;
        self.uploaded = None;
        Ok(())
    }

    /// Selects the trajectory through the uploaded CSV text `csv` for the next start,
    /// with the checks of a configured CSV file (`[limits]`, the `csv_*` keys).
    fn upload_trajectory(&mut self, name: &str, csv: &str) -> Result<()> {
        self.may_change_trajectory()?;
        let reference = &self.config.reference;
        reference.validate()?;
        let limits = ehs_plant::controller::path_limits(&self.config);
        let path = CsvPath::parse(name, csv, &reference.csv_options(&limits))
            .context("cannot build the uploaded trajectory")?;
        let shared: Arc<dyn Trajectory> = Arc::new(path);
        let t = SharedTrajectory(shared);
        self.trajectory = t.clone();
        self.push_update(Update::Trajectory(t))?;
        self.uploaded = Some(name.to_owned());
        Ok(())
    }

    /// The run's history, if `keep_history` was asked for.
    pub fn history(&self) -> Option<&History> {
        self.records.history()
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
            || new.sim != self.config.sim
            || new.controller.kind != self.config.controller.kind
            || new.controller.period_s != self.config.controller.period_s;
        if needs_restart {
            bail!(
                "reload refused: [plant], [bus], [sim] (and its plant file), [realtime], the control law and the period need a restart of ehsd"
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
            self.uploaded = None;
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
            self.records.add(r, &self.config)?;
        }
        if let Ok(mut snapshot) = self.socket.snapshot.lock() {
            *snapshot = Some(self.telemetry_line());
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

    /// A one-line status for the terminal and the systemd status.
    pub fn status_line(&self) -> String {
        let r = &self.records.last;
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
            while let Ok((req, reply)) = self.socket.requests.try_recv() {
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
            let r = &d.records.last;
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
        self.socket.stop.store(true, Ordering::Release);
        if let Some(server) = self.socket.thread.take() {
            let _ = server.join();
        }
        let exit = match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(Ok(exit))) => exit,
            Some(Ok(Err(e))) => bail!("the control thread failed: {e}"),
            Some(Err(_)) => bail!("the control thread panicked"),
            None => bail!("the control thread is gone"),
        };
        while let Ok(r) = self.rings.telemetry.pop() {
            self.records.add(r, &self.config)?;
        }
        self.rings.samples.drain();
        self.records.flush()?;
        info!(
            uptime_s = self.started.elapsed().as_secs_f64(),
            "stopped; valve de-energised"
        );
        Ok(Summary {
            rmse_deg: self.records.tracking().rms_deg(),
            max_abs_err_deg: self.records.tracking().peak_deg(),
            cycles: exit.counters.cycles,
            overruns: exit.counters.overruns,
            missed_deadlines: exit.counters.missed_deadlines,
            worst_consecutive_missed: exit.counters.worst_consecutive_missed,
            dead_time_s: self.config.plant.dead_time_s,
            wakeup_latency_us: self.rings.samples.latency().into(),
            exec_time_us: self.rings.samples.exec_time().into(),
            faults: self.records.faults().to_vec(),
            max_abs_divergence_deg: self.records.divergence_peak_deg(),
            estimates: self.records.last.estimates.online(),
            warnings: self.records.raised().to_vec(),
            final_state: final_state.name().into(),
            degraded: self.degraded,
            telemetry_dropped: self.shared.telemetry_dropped.load(Ordering::Relaxed),
        })
    }
}
