//! Operator requests from the control socket: each becomes a command for the control
//! thread (with its reply), a trajectory for the next start, a reload or a status.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::{Context, Result, bail};
use ehs_config::Config;
use ehs_socket::{Request, Response};
use ehs_trajectory::{CsvPath, Trajectory, TrajectoryError, TrajectorySpec};

use super::sinks::Note;
use super::{Daemon, JointRun, STATE_WAIT_S};
use ehs_loop::core::{Command, SharedTrajectory};
use ehs_loop::rt::{JointUpdate, Update};
use ehs_loop::telemetry::StateCode;

/// The configured trajectory, refused if it or the blend that starts it from any angle
/// in the soft band demands more than `[limits]` allow (`TrajectorySpec::build_checked`:
/// a CSV file's angles, speed and acceleration; a built-in trajectory's, named by its
/// `[reference]` key and the `[limits]` key it exceeds). At start-up, on a reload and on
/// `ehsctl start NAME` alike.
pub(super) fn build_trajectory(config: &Config) -> Result<SharedTrajectory> {
    let limits = config.path_limits();
    let t = match config
        .reference
        .trajectory
        .build_checked(&config.reference, &limits)
    {
        Ok(t) => t,
        Err(TrajectoryError::BeyondLimits(b)) => bail!(
            "[reference] {}: {}",
            b.key,
            b.reason(Config::path_limit_name(b.limit))
        ),
        Err(e) => return Err(e).context("cannot build the [reference] trajectory"),
    };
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
                    && let Err(e) = self.select_trajectory(&name, None)
                {
                    return Response::error(format!("{e:#}"));
                }
                done(self.command(Command::Start), "running")
            }
            Request::Trajectory { name, joint } => {
                let r = self.select_trajectory(&name, joint.as_deref());
                done(r, "trajectory selected for the next start")
            }
            Request::UploadTrajectory { name, csv, joint } => {
                let r = self.upload_trajectory(&name, &csv, joint.as_deref());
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

    /// The joints a trajectory request is for: `joint`'s index, or every joint's if
    /// none is named (`every`), else refused with the joints' names.
    fn joints_for(&self, joint: Option<&str>, every: bool) -> Result<Vec<usize>> {
        let names = || {
            self.joints
                .iter()
                .map(JointRun::name)
                .collect::<Vec<_>>()
                .join(", ")
        };
        match joint {
            Some(name) => match self.joints.iter().position(|j| j.name() == name) {
                Some(i) => Ok(vec![i]),
                None => bail!("no joint '{name}' (joints: {})", names()),
            },
            None if every || self.joints.len() == 1 => Ok((0..self.joints.len()).collect()),
            None => bail!(
                "an uploaded trajectory is one joint's path and ehsd drives {} joints ({}): \
                 give --joint NAME",
                self.joints.len(),
                names()
            ),
        }
    }

    /// Selects the built-in trajectory `name` for the next start, on `joint` or, if none
    /// is named, on every joint (each within its own `[limits]`, at its own
    /// `phase_offset`). A file name is refused: the daemon opens no file a client names
    /// (uploads carry the samples).
    fn select_trajectory(&mut self, name: &str, joint: Option<&str>) -> Result<()> {
        self.may_change_trajectory()?;
        let chosen = self.joints_for(joint, true)?;
        let spec: TrajectorySpec = name
            .parse()
            .with_context(|| format!("trajectory '{name}'"))?;
        if let TrajectorySpec::Csv(_) = spec {
            bail!("trajectory '{name}' is a file: ehsd opens no file a client names");
        }
        let several = self.joints.len() > 1;
        let mut built = Vec::new();
        for &i in &chosen {
            let joint = &self.joints[i];
            let mut view = joint.view.clone();
            view.reference.trajectory = spec.clone();
            let t = build_trajectory(&view).map_err(|e| {
                if several {
                    e.context(format!("joint \"{}\"", joint.name()))
                } else {
                    e
                }
            })?;
            built.push((i, view, t));
        }
        self.use_trajectories(built.iter().map(|(i, _, t)| (*i, t.clone())).collect())?;
        for (i, view, _) in built {
            self.joints[i].view = view;
            self.joints[i].uploaded = None;
        }
        if joint.is_none() {
            self.config.reference.trajectory = spec;
        }
        Ok(())
    }

    /// Selects the trajectory through the uploaded CSV text `csv` for the next start of
    /// `joint` (needed with several joints), with the checks of a configured CSV file
    /// (its `[limits]`, the `csv_*` keys).
    fn upload_trajectory(&mut self, name: &str, csv: &str, joint: Option<&str>) -> Result<()> {
        self.may_change_trajectory()?;
        let i = self.joints_for(joint, false)?[0];
        let upload = Upload {
            name: name.to_owned(),
            csv: csv.to_owned(),
        };
        let t = upload.build(&self.joints[i].view)?;
        self.use_trajectories(vec![(i, t)])?;
        self.joints[i].uploaded = Some(upload);
        Ok(())
    }

    /// Hands each joint of `trajectories` (by index) its trajectory for the next start
    /// (with its configured blend), all at once; the other joints keep theirs.
    fn use_trajectories(&mut self, trajectories: Vec<(usize, SharedTrajectory)>) -> Result<()> {
        let joints = self
            .joints
            .iter()
            .enumerate()
            .map(|(i, joint)| JointUpdate {
                trajectory: trajectories
                    .iter()
                    .find(|(j, _)| *j == i)
                    .map(|(_, t)| (t.clone(), joint.view.reference.blend_s)),
                ..JointUpdate::default()
            })
            .collect();
        self.apply_update(Update {
            joints,
            ..Update::default()
        })?;
        for (i, t) in trajectories {
            self.joints[i].trajectory = t;
        }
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
    /// `[limits]` and `csv_*` keys, the blend into it from the soft band included.
    pub(super) fn build(&self, config: &Config) -> Result<SharedTrajectory> {
        let reference = &config.reference;
        reference.validate()?;
        let limits = config.path_limits();
        let path = CsvPath::parse(&self.name, &self.csv, &reference.csv_options(&limits))
            .context("cannot build the uploaded trajectory")?;
        if let Err(TrajectoryError::BeyondLimits(b)) = path.check_blend(reference.blend_s, &limits)
        {
            bail!(
                "[reference] {}: {}",
                b.key,
                b.reason(Config::path_limit_name(b.limit))
            );
        }
        let shared: Arc<dyn Trajectory> = Arc::new(path);
        Ok(SharedTrajectory(shared))
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    /// The repository's `config/NAME`, its `config/` paths made absolute.
    fn shipped(name: &str) -> Config {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        let text = std::fs::read_to_string(format!("{root}/config/{name}"))
            .expect("shipped config")
            .replace("\"config/", &format!("\"{root}/config/"));
        Config::parse(&text, Path::new(name)).expect("valid")
    }

    #[test]
    fn every_shipped_configuration_builds_its_trajectory() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config");
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .expect("config/")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".toml"))
            .collect();
        names.sort();
        assert!(names.len() >= 3, "{names:?}");
        for name in names {
            let config = shipped(&name);
            if let Err(e) = build_trajectory(&config) {
                panic!("{name}: {e:#}");
            }
        }
    }

    #[test]
    fn a_builtin_trajectory_beyond_the_limits_is_refused_naming_both_keys() {
        let refusal = |edit: &dyn Fn(&mut Config)| {
            let mut config = shipped("sim.toml");
            edit(&mut config);
            format!("{:#}", build_trajectory(&config).err().expect("refused"))
        };
        assert_eq!(
            refusal(&|c| {
                c.reference.trajectory = TrajectorySpec::Sine;
                c.reference.sine_amplitude_deg = 80.0;
            }),
            "[reference] sine_amplitude_deg: the sine reaches -70.00 deg, below [limits] \
             angle_soft_min_deg = -20 deg"
        );
        assert_eq!(
            refusal(&|c| {
                c.reference.trajectory = TrajectorySpec::Step;
                c.reference.step_targets_deg = vec![59.0, -29.0];
            }),
            "[reference] step_targets_deg: step target 1 reaches 59.00 deg, above [limits] \
             angle_soft_max_deg = 45 deg"
        );
        assert_eq!(
            refusal(&|c| {
                c.reference.trajectory = TrajectorySpec::Sine;
                c.reference.sine_frequency_hz = 5.0;
            }),
            "[reference] sine_frequency_hz: the sine reaches 10.97 rad/s at t = 0.000 s, \
             above [limits] velocity_max_rad_s = 5 rad/s"
        );
        let blend = refusal(&|c| c.reference.blend_s = 0.2);
        assert!(
            blend.starts_with("[reference] blend_s: the blend from ")
                && blend.contains("into the gait reaches"),
            "{blend}"
        );
        // Other failures keep their context.
        let csv = refusal(&|c| c.reference.trajectory = "/nonexistent/ehs.csv".parse().unwrap());
        assert!(
            csv.starts_with("cannot build the [reference] trajectory: "),
            "{csv}"
        );
    }
}
