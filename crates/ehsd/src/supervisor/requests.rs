//! Operator requests from the control socket: each becomes a command for the control
//! thread (with its reply), a trajectory for the next start, a reload or a status.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::{Context, Result, bail};
use ehs_config::Config;
use ehs_ctl::{Request, Response};
use ehs_trajectory::{CsvPath, Trajectory, TrajectorySpec};

use super::sinks::Note;
use super::{Daemon, STATE_WAIT_S};
use crate::core::{Command, SharedTrajectory};
use crate::rt::Update;
use crate::telemetry::StateCode;

/// The configured trajectory, refused if it demands more than `[limits]` allow (a CSV
/// file's speed or angle, the excitation's angle band).
pub(super) fn build_trajectory(config: &Config) -> Result<SharedTrajectory> {
    let limits = config.path_limits();
    let t = config
        .reference
        .trajectory
        .build_within(&config.reference, &limits)
        .context("cannot build the [reference] trajectory")?;
    let shared: Arc<dyn Trajectory> = Arc::from(t);
    Ok(SharedTrajectory(shared))
}

impl Daemon {
    /// Answers one socket request (on the supervisor thread).
    pub(super) fn answer(&mut self, req: Request) -> Response {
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
                let r = self.reload_noted();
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
        let mut config = self.config.clone();
        config.reference.trajectory = name
            .parse()
            .with_context(|| format!("trajectory '{name}'"))?;
        if let TrajectorySpec::Csv(_) = config.reference.trajectory {
            bail!("trajectory '{name}' is a file: ehsd opens no file a client names");
        }
        let t = build_trajectory(&config)?;
        self.use_trajectory(t)?;
        self.config = config;
        self.uploaded = None;
        Ok(())
    }

    /// Selects the trajectory through the uploaded CSV text `csv` for the next start,
    /// with the checks of a configured CSV file (`[limits]`, the `csv_*` keys).
    fn upload_trajectory(&mut self, name: &str, csv: &str) -> Result<()> {
        self.may_change_trajectory()?;
        let upload = Upload {
            name: name.to_owned(),
            csv: csv.to_owned(),
        };
        let t = upload.build(&self.config)?;
        self.use_trajectory(t)?;
        self.uploaded = Some(upload);
        Ok(())
    }

    /// Hands `t` to the control thread for the next start (with the configured blend).
    fn use_trajectory(&mut self, t: SharedTrajectory) -> Result<()> {
        let blend_s = self.config.reference.blend_s;
        self.apply_update(Update {
            trajectory: Some((t.clone(), blend_s)),
            ..Update::default()
        })?;
        self.trajectory = t;
        Ok(())
    }

    /// Sends a command to the control thread and waits for its reply (an e-stop only
    /// sets the control thread's flag).
    pub(super) fn command(&mut self, command: Command) -> Result<()> {
        let result = self.command_unnoted(command);
        let name = format!("{command:?}").to_lowercase();
        let line = match &result {
            Ok(()) => format!("{name}: accepted"),
            Err(e) => format!("{name}: refused: {e:#}"),
        };
        self.sinks.note(&Note::Command(&line));
        result
    }

    /// [`Daemon::command`] without telling the sinks.
    fn command_unnoted(&mut self, command: Command) -> Result<()> {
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

    /// Hands `update` to the control thread and waits until it comes back: applied
    /// whole, or refused whole (why).
    pub(super) fn apply_update(&mut self, mut update: Update) -> Result<()> {
        self.seq += 1;
        let seq = self.seq;
        update.seq = seq;
        if self.rings.updates.push(Box::new(update)).is_err() {
            bail!("the control thread is not taking updates");
        }
        let outcome = self.pump_until(STATE_WAIT_S, |d| {
            d.update_outcome.take_if(|(s, _)| *s == seq).map(|(_, o)| o)
        })?;
        match outcome {
            Some(result) => result.map_err(|r| anyhow::anyhow!("{r}")),
            None => bail!("the control thread did not take the update within {STATE_WAIT_S} s"),
        }
    }
}

/// A trajectory an operator uploaded: its name and CSV text, kept so that new `[limits]`
/// check it again.
#[derive(Clone, Debug)]
pub(super) struct Upload {
    /// The name its client gave it (status shows it).
    pub(super) name: String,
    /// The CSV text.
    pub(super) csv: String,
}

impl Upload {
    /// The trajectory, with the checks of a configured CSV file under `config`'s
    /// `[limits]` and `csv_*` keys.
    pub(super) fn build(&self, config: &Config) -> Result<SharedTrajectory> {
        let reference = &config.reference;
        reference.validate()?;
        let limits = config.path_limits();
        let path = CsvPath::parse(&self.name, &self.csv, &reference.csv_options(&limits))
            .context("cannot build the uploaded trajectory")?;
        let shared: Arc<dyn Trajectory> = Arc::new(path);
        Ok(SharedTrajectory(shared))
    }
}
