//! Reload policy: a reload is all or nothing. The new file is read, every changed key is
//! classified ([`ehs_config::reload`]: applied by a reload, or a restart), and a change of
//! a restart key refuses the whole reload, naming the keys. Everything the changes need is
//! built and checked first (the trajectory against the new `[limits]`, new gains in
//! closed loop); then the control thread applies it in one step at a period boundary
//! ([`Update`]), or refuses it whole. Only then does the supervisor's configuration (and
//! the status's limits and checksum) become the new one.

use anyhow::{Context, Result, bail};
use ehs_config::Config;
use ehs_config::reload::{Change, OnReload, changes};
use tracing::info;

use super::sinks::Note;
use super::{Daemon, JointRun, LoadedConfig, requests};
use ehs_loop::core::SharedTrajectory;
use ehs_loop::rt::{JointUpdate, SafetySettings, Update};

impl Daemon {
    /// [`Daemon::reload`], told to the sinks: the file as read when applied, why when
    /// refused.
    pub(super) fn reload_noted(&mut self) -> Result<()> {
        match self.reload() {
            Ok(text) => {
                self.sinks.note(&Note::Reload(Ok(text.as_bytes())));
                Ok(())
            }
            Err(e) => {
                self.sinks.note(&Note::Reload(Err(&format!("{e:#}"))));
                Err(e)
            }
        }
    }

    /// Reloads the configuration file, all or nothing; the text applied.
    pub(super) fn reload(&mut self) -> Result<String> {
        let loaded = LoadedConfig::load(&self.options.config_path).context("reload refused")?;
        let new = &loaded.config;
        let changed = changes(&self.config, new);
        let restart: Vec<String> = changed
            .iter()
            .filter(|c| c.on_reload == OnReload::NeedsRestart)
            .map(Change::display_key)
            .collect();
        if !restart.is_empty() {
            bail!(
                "reload refused, nothing applied: {} need{} a restart of ehsd",
                restart.join(", "),
                if restart.len() == 1 { "s" } else { "" }
            );
        }
        let (update, trajectories) = self
            .build_update(new)
            .context("reload refused, nothing applied")?;
        if update
            .joints
            .iter()
            .any(|j| j.safety.is_some() || j.controller.is_some() || j.trajectory.is_some())
        {
            self.apply_update(update)
                .context("reload refused, nothing applied")?;
        }
        for (joint, (new_joint, t)) in self
            .joints
            .iter_mut()
            .zip(new.joints().iter().zip(trajectories))
        {
            let view = new.joint_view(new_joint);
            if let Some(t) = t {
                joint.trajectory = t;
                if view.reference != joint.view.reference {
                    joint.uploaded = None;
                }
            }
            joint.view = view;
        }
        let keys: Vec<String> = changed.iter().map(Change::display_key).collect();
        info!(
            path = %self.options.config_path.display(),
            sha256 = %loaded.sha256,
            "configuration reloaded: {}",
            if keys.is_empty() { "no key changed".to_owned() } else { keys.join(", ") }
        );
        self.config = loaded.config;
        self.config_sha256 = loaded.sha256;
        self.last_reload = Some(format!(
            "{:.3} s after start",
            self.started.elapsed().as_secs_f64()
        ));
        Ok(loaded.text)
    }

    /// Everything `new` changes for the control thread, every joint's, built and
    /// checked: new gains pass the closed-loop check, each trajectory is built within its
    /// joint's new `[limits]`. With each joint's new trajectory, if it has one.
    #[allow(clippy::type_complexity)]
    fn build_update(&self, new: &Config) -> Result<(Update, Vec<Option<SharedTrajectory>>)> {
        let several = self.joints.len() > 1;
        let mut update = Update::default();
        let mut trajectories = Vec::new();
        for (run, joint) in self.joints.iter().zip(new.joints()) {
            let view = new.joint_view(joint);
            let (part, t) = self.build_joint_update(run, &view).map_err(|e| {
                if several {
                    e.context(format!("joint \"{}\"", joint.name))
                } else {
                    e
                }
            })?;
            update.joints.push(part);
            trajectories.push(t);
        }
        Ok((update, trajectories))
    }

    /// What the new view `new` of the joint `run` changes for it.
    fn build_joint_update(
        &self,
        run: &JointRun,
        new: &Config,
    ) -> Result<(JointUpdate, Option<SharedTrajectory>)> {
        let old = &run.view;
        let mut update = JointUpdate::default();
        if new.controller != old.controller {
            let theta = run.record.last.theta_meas_rad;
            check_controller(new, if theta.is_finite() { theta } else { 0.0 })?;
            update.controller = Some(new.controller.clone());
        }
        if new.limits != old.limits || new.safety != old.safety {
            update.safety = Some(SafetySettings {
                limits: new.limits.si(),
                safety: new.safety.clone(),
            });
        }
        // New limits re-check the trajectory in force, even when `[reference]` is the
        // same: a trajectory is never left running outside the band it must keep.
        let mut trajectory = None;
        if new.reference != old.reference || update.safety.is_some() {
            let t = match &run.uploaded {
                Some(upload) if new.reference == old.reference => upload
                    .build(new)
                    .with_context(|| format!("the uploaded trajectory '{}'", upload.name))?,
                _ => requests::build_trajectory(new)?,
            };
            update.trajectory = Some((t.clone(), new.reference.blend_s));
            trajectory = Some(t);
        }
        Ok((update, trajectory))
    }
}

/// The closed-loop check of `config`'s controller settings on its own model (`[plant]`,
/// the dead time included) from rest at `theta_rad` (`ehs_control::check_gains`):
/// settings that let the joint run away, saturate the valve or chatter are refused with
/// the figure that fails.
pub(super) fn check_controller(config: &Config, theta_rad: f64) -> Result<()> {
    ehs_control::check_gains(&config.controller, &config.plant, theta_rad)
        .map(|_| ())
        .map_err(|refusal| anyhow::anyhow!("[controller] gains refused: {refusal}"))
}
