//! The supervisor (not real-time), by role: the backend ([`backend`]), the threads
//! (`threads`), operator requests (`requests`), reloads (`reload`), the telemetry
//! sinks ([`sinks`]: black box, CSV, plots), the run's record (`run_record`), the status
//! (`status`) and the summary ([`summary`]). Its loop waits on the socket's requests,
//! the signals and a tick with `select!`; each tick drains the control thread's rings
//! into the sinks, feeds the systemd watchdog while the control thread's heartbeat
//! advances, and shows the status line.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use crossbeam_channel::{never, select, tick};
use ehs_config::Config;
use tracing::{error, info, warn};

use ehs_loop::core::{Command, SharedTrajectory, UpdateRefusal};
use ehs_loop::rt::{self, Ends, Shared};
use ehs_loop::telemetry::StateCode;
use lock::InstanceLock;
use run_record::RunRecord;
use signals::{SignalEvent, SignalEvents};
use sinks::Sinks;
use summary::RunSummary;
use threads::{ControlThread, SocketThread};

pub mod backend;
pub mod dirs;
pub mod exit;
mod lock;
mod reload;
mod requests;
mod run_record;
pub mod signals;
pub mod sinks;
mod status;
pub mod summary;
mod threads;

/// How long the supervisor waits for the control thread to reach a state, s.
const STATE_WAIT_S: f64 = 5.0;
/// The supervisor's tick: rings drained, watchdog fed.
const TICK: Duration = Duration::from_millis(10);

/// Options from the command line.
pub struct RunOptions {
    /// The configuration file (for reloads).
    pub config_path: PathBuf,
    /// Run the configured trajectory this long, then stop and exit.
    pub duration_s: Option<f64>,
    /// Print a live status line on the terminal.
    pub live: bool,
    /// Plot the run into this directory when it ends.
    pub plots: Option<PathBuf>,
    /// Record the run as MCAP here (instead of `[telemetry] mcap_path`).
    pub mcap: Option<PathBuf>,
    /// The summary is written here when the run ends (by the caller); its directory is
    /// created at start.
    pub summary: Option<PathBuf>,
}

/// The control thread's heartbeat as the supervisor last saw it move.
struct Heartbeat {
    count: u64,
    seen: Instant,
}

/// One joint as the supervisor keeps it.
struct JointRun {
    /// The configuration as the joint sees it (`Config::joint_view`).
    view: Config,
    /// Its trajectory for the next start.
    trajectory: SharedTrajectory,
    /// What its records showed.
    record: RunRecord,
    /// The uploaded trajectory it uses (status shows its name).
    uploaded: Option<requests::Upload>,
}

impl JointRun {
    /// The joint's name.
    fn name(&self) -> &str {
        &self.view.joints()[0].name
    }

    /// Its trajectory's name: the uploaded file's, or the configured one's.
    fn trajectory_name(&self) -> String {
        self.uploaded.as_ref().map_or_else(
            || self.view.reference.trajectory.to_string(),
            |u| u.name.clone(),
        )
    }
}

/// The joints of `config`, each with its view and its trajectory (built and checked
/// within its own `[limits]`).
fn joint_runs(config: &Config) -> Result<Vec<JointRun>> {
    let several = config.joints().len() > 1;
    config
        .joints()
        .iter()
        .map(|joint| {
            let view = config.joint_view(joint);
            let trajectory = requests::build_trajectory(&view).map_err(|e| {
                if several {
                    e.context(format!("joint \"{}\"", joint.name))
                } else {
                    e
                }
            })?;
            Ok(JointRun {
                view,
                trajectory,
                record: RunRecord::default(),
                uploaded: None,
            })
        })
        .collect()
}

/// The running daemon, seen from the supervisor.
pub struct Daemon {
    _lock: InstanceLock,
    config: Config,
    options: RunOptions,
    shared: Arc<Shared>,
    rings: Ends,
    control: Option<ControlThread>,
    socket: SocketThread,
    /// Every joint, in configuration order (the records' `joint` index).
    joints: Vec<JointRun>,
    /// Their names, in the same order.
    names: Vec<String>,
    /// Lines of the live status on the terminal now (0 before the first).
    live_lines: usize,
    seq: u64,
    sinks: Sinks,
    degraded: bool,
    heartbeat: Heartbeat,
    started: Instant,
    last_reload: Option<String>,
    /// SHA-256 of the configuration file's text in force (status shows it).
    config_sha256: String,
    /// The outcome of the newest update the control thread handed back, by its number.
    update_outcome: Option<(u64, Result<(), UpdateRefusal>)>,
}

/// The instance lock of `config`'s socket and of the files the run writes under a fixed
/// name: the telemetry CSV, the MCAP recording (`--mcap` or `[telemetry] mcap_path`).
fn take_lock(config: &Config, options: &RunOptions) -> Result<InstanceLock> {
    let t = &config.telemetry;
    let mut outputs = Vec::new();
    if !t.csv_path.is_empty() {
        outputs.push(lock::Output {
            path: Path::new(&t.csv_path),
            setting: "[telemetry] csv_path",
        });
    }
    match (&options.mcap, t.mcap_path.as_str()) {
        (Some(path), _) => outputs.push(lock::Output {
            path,
            setting: "--mcap",
        }),
        (None, "") => {}
        (None, path) => outputs.push(lock::Output {
            path: Path::new(path),
            setting: "[telemetry] mcap_path",
        }),
    }
    InstanceLock::take(Path::new(&config.daemon.socket_path), &outputs)
}

/// A configuration as loaded: its values and the SHA-256 of the text they came from.
pub struct LoadedConfig {
    /// The values.
    pub config: Config,
    /// The file's text as read and validated.
    pub text: String,
    /// SHA-256 of `text`, hex.
    pub sha256: String,
}

impl LoadedConfig {
    /// Reads and validates the file at `path` ([`Config::load`]).
    pub fn load(path: &Path) -> Result<Self, ehs_config::ConfigError> {
        let (config, text) = Config::load_with_text(path)?;
        let sha256 = ehs_mcap::sha256_hex(text.as_bytes());
        Ok(Self {
            config,
            text,
            sha256,
        })
    }
}

impl Daemon {
    /// Creates the directories of the files it writes ([`dirs`]), takes the instance
    /// lock, checks the gains (on the controller's model, from rest at
    /// 0 rad), builds the trajectory and opens the sinks (failures there are refused
    /// starts, [`exit::RefusedStart`]), opens the backend, starts the
    /// control thread and waits for its start-up report, then opens the control socket.
    pub fn start(loaded: LoadedConfig, options: RunOptions) -> Result<Self> {
        let LoadedConfig { config, sha256, .. } = loaded;
        let files = dirs::CommandLineFiles {
            summary: options.summary.as_deref(),
            plots: options.plots.as_deref(),
            mcap: options.mcap.as_deref(),
        };
        dirs::create(&dirs::needed(&config, files)).map_err(exit::refused)?;
        let lock = take_lock(&config, &options).map_err(exit::refused)?;
        for joint in config.joints() {
            reload::check_controller(&config.joint_view(joint), 0.0).map_err(exit::refused)?;
        }
        let joints = joint_runs(&config).map_err(exit::refused)?;
        for load in config.bus_loads() {
            match load.warning() {
                Some(warning) => warn!("{warning}"),
                None => info!("{}", load.describe()),
            }
        }
        let outputs = sinks::Outputs {
            config_path: &options.config_path,
            plots: options.plots.as_deref(),
            mcap: options.mcap.as_deref(),
        };
        let sinks = Sinks::open(&config, outputs).map_err(exit::refused)?;
        let shared = Arc::new(Shared::default());
        let (channels, rings) = rt::rings(64, 8, config.telemetry.ring_capacity)?;
        let trajectories: Vec<SharedTrajectory> =
            joints.iter().map(|j| j.trajectory.clone()).collect();
        let (control, degraded) = backend::start(&config, &trajectories, channels, &shared)?;
        let socket = threads::serve_socket(&config, &shared)?;
        Ok(Self {
            _lock: lock,
            config,
            options,
            shared,
            rings,
            control: Some(control),
            socket,
            names: joints.iter().map(|j| j.name().to_owned()).collect(),
            live_lines: 0,
            joints,
            seq: 0,
            sinks,
            degraded,
            heartbeat: Heartbeat {
                count: 0,
                seen: Instant::now(),
            },
            started: Instant::now(),
            last_reload: None,
            config_sha256: sha256,
            update_outcome: None,
        })
    }

    /// The state of the last period.
    pub fn state(&self) -> StateCode {
        StateCode::from_code(self.shared.state.load(Ordering::Acquire))
    }

    /// Runs until a stop signal or the end of `--duration`, then stops cleanly: answers
    /// requests, reloads on SIGHUP, drains the rings every tick. A `--duration` is
    /// measured on the records' clock (the control clock: simulated time on the sim
    /// backend, so that a run's result does not depend on the machine's speed), from the
    /// start of the trajectory.
    pub fn run(&mut self, signals: &SignalEvents) -> Result<RunSummary> {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
        let end_s = match self.options.duration_s {
            Some(duration_s) => {
                self.start_timed_run(duration_s)?;
                let end_s = self.last().t_s + duration_s;
                for joint in &mut self.joints {
                    joint.record.tracking_until_s = Some(end_s);
                }
                Some(end_s)
            }
            None => None,
        };
        let ticks = tick(TICK);
        let mut requests = self.socket.requests.clone();
        let mut last_status = Instant::now();
        loop {
            select! {
                recv(requests) -> pending => match pending {
                    Ok((request, reply)) => {
                        let _ = reply.send(self.answer(request));
                    }
                    // The socket thread ended (and logged why): control goes on.
                    Err(_) => requests = never(),
                },
                recv(signals.events) -> event => match event {
                    Ok(SignalEvent::Reload) => self.reload_logged(),
                    Ok(SignalEvent::Stop) | Err(_) => break,
                },
                recv(ticks) -> _ => {
                    self.drain()?;
                    if last_status.elapsed().as_secs_f64() >= self.config.telemetry.log_interval_s {
                        last_status = Instant::now();
                        self.show_status();
                    }
                    if end_s.is_some_and(|end_s| self.last().t_s >= end_s) {
                        break;
                    }
                }
            }
        }
        if self.options.live {
            eprintln!();
        }
        self.shutdown()
    }

    /// `--duration`: waits for sensor frames, arms, starts the configured trajectory.
    fn start_timed_run(&mut self, duration_s: f64) -> Result<()> {
        self.wait_for_sensor()?;
        self.command(Command::Arm)?;
        self.wait_for(StateCode::Armed)?;
        self.command(Command::Start)?;
        info!(duration_s, "running the configured trajectory");
        Ok(())
    }

    /// Drains the rings once: telemetry into the record and the sinks, freed updates,
    /// latency samples; feeds the watchdog while the control thread's heartbeat moves.
    fn drain(&mut self) -> Result<()> {
        self.drain_telemetry();
        if let Ok(mut snapshot) = self.socket.snapshot.lock() {
            for ((_, line), joint) in snapshot.iter_mut().zip(&self.joints) {
                if joint.record.last.cycle > 0 {
                    *line = Some(joint.record.last.line());
                }
            }
        }
        while let Ok(old) = self.rings.retired.pop() {
            if let Some(outcome) = old.outcome {
                self.update_outcome = Some((old.seq, outcome));
            }
            // What it replaced is freed here, off the control thread.
            drop(old);
        }
        self.rings.samples.drain();
        self.watch_heartbeat()
    }

    /// Every record waiting in the telemetry ring, into the run's record and the sinks.
    fn drain_telemetry(&mut self) {
        while let Ok(r) = self.rings.telemetry.pop() {
            let Some(joint) = self.joints.get_mut(usize::from(r.joint)) else {
                continue;
            };
            joint.record.add(&r, &joint.view, &self.names);
            self.sinks.take(&r, &joint.view);
        }
    }

    /// The newest record of the first joint (every joint's has the same cycle and time).
    fn last(&self) -> &ehs_loop::telemetry::CycleRecord {
        &self.joints[0].record.last
    }

    /// Feeds the systemd watchdog while the control thread's heartbeat advances; a
    /// heartbeat that stands still, or a control thread that ended, ends the daemon.
    fn watch_heartbeat(&mut self) -> Result<()> {
        let count = self.shared.heartbeat.load(Ordering::Acquire);
        if count != self.heartbeat.count {
            self.heartbeat = Heartbeat {
                count,
                seen: Instant::now(),
            };
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
        } else if self.heartbeat.seen.elapsed().as_secs_f64() > self.config.daemon.control_stall_s {
            // The valve node's deadman has zeroed the current long ago; end the process
            // (its CAN socket closes) so that systemd restarts it, disabled.
            bail!(
                "the control thread stalled: no heartbeat for {} ms",
                self.heartbeat.seen.elapsed().as_millis()
            );
        }
        if self.control.as_ref().is_some_and(|t| t.is_finished()) {
            bail!("the control thread stopped unexpectedly");
        }
        Ok(())
    }

    /// The status line, on the terminal or in the log, and as the systemd status.
    /// The status, a line per joint, on the terminal (rewritten in place) or in the
    /// log, and as the systemd status (one line: the joints' lines joined by ` | `).
    fn show_status(&mut self) {
        let lines = self.status_lines();
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&lines.join(" | "))]);
        if self.options.live {
            // Back to the first line of the previous status, then each line cleared.
            let up = self.live_lines.saturating_sub(1);
            let back = if up > 0 {
                format!("\x1b[{up}A")
            } else {
                String::new()
            };
            eprint!("\r{back}\x1b[2K{}", lines.join("\n\x1b[2K"));
            self.live_lines = lines.len();
        } else {
            for line in &lines {
                info!("{line}");
            }
        }
    }

    /// Reloads the configuration, logging a refusal.
    fn reload_logged(&mut self) {
        if let Err(e) = self.reload_noted() {
            error!("{e:#}");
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
            self.drain()?;
            if let Some(value) = done(self) {
                return Ok(Some(value));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(None)
    }

    /// Waits until the control thread reports `want`.
    fn wait_for(&mut self, want: StateCode) -> Result<()> {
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

    fn wait_for_sensor(&mut self) -> Result<()> {
        let fresh = |d: &mut Self| {
            d.joints
                .iter()
                .all(|j| {
                    let r = &j.record.last;
                    r.cycle > 0 && r.theta_meas_rad.is_finite() && r.sensor_age_s < 0.01
                })
                .then_some(())
        };
        if self.pump_until(STATE_WAIT_S, fresh)?.is_none() {
            bail!("no sensor frames from the joint within {STATE_WAIT_S} s");
        }
        Ok(())
    }

    /// Controlled stop (valve ramped to zero), then ends the threads; the summary.
    fn shutdown(&mut self) -> Result<RunSummary> {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
        if matches!(self.state(), StateCode::Running | StateCode::Holding) {
            self.command(Command::Stop)?;
        }
        if !matches!(self.state(), StateCode::Faulted | StateCode::EStopped) {
            let _ = self.command(Command::Stop);
            self.wait_for(StateCode::Disabled)?;
        }
        self.drain()?;
        let final_state = self.state();
        self.shared.stop.store(true, Ordering::Release);
        self.socket.stop.store(true, Ordering::Release);
        if let Some(server) = self.socket.thread.take() {
            let _ = server.join();
        }
        let exit = match self.control.take().map(std::thread::JoinHandle::join) {
            Some(Ok(Ok(exit))) => exit,
            Some(Ok(Err(e))) => bail!("the control thread failed: {e}"),
            Some(Err(_)) => bail!("the control thread panicked"),
            None => bail!("the control thread is gone"),
        };
        self.drain_telemetry();
        self.rings.samples.drain();
        self.sinks.note(&sinks::Note::End(&summary::latency_stats(
            &exit.counters,
            &self.rings.samples,
        )));
        self.sinks.finish();
        info!(
            uptime_s = self.started.elapsed().as_secs_f64(),
            "stopped; valve de-energised"
        );
        Ok(self.summary(&exit.counters, final_state))
    }
}

#[cfg(test)]
mod tests;
