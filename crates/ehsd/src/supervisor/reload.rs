//! Reload policy: what a new configuration file may change while the daemon runs, how
//! the changes reach the control thread, and the closed-loop check new gains must pass
//! first (at start-up too).

use anyhow::{Context, Result, bail};
use ehs_config::Config;
use tracing::info;

use super::sinks::Note;
use super::{Daemon, STATE_WAIT_S, requests};
use crate::rt::{SafetyUpdate, Update};
use crate::telemetry::StateCode;

impl Daemon {
    /// [`Daemon::reload`], told to the sinks: the file as read when applied, why when
    /// refused.
    pub(super) fn reload_noted(&mut self) -> Result<()> {
        let result = self.reload();
        match &result {
            Ok(()) => match std::fs::read(&self.options.config_path) {
                Ok(content) => self.sinks.note(&Note::Reload(Ok(&content))),
                Err(e) => self.sinks.note(&Note::Reload(Err(&format!(
                    "applied, but cannot read {} again: {e}",
                    self.options.config_path.display()
                )))),
            },
            Err(e) => self.sinks.note(&Note::Reload(Err(&format!("{e:#}")))),
        }
        result
    }

    /// Reloads the configuration file: invalid files and changes that are unsafe while
    /// the joint is armed are rejected and the running configuration stays.
    pub(super) fn reload(&mut self) -> Result<()> {
        let new = Config::load(&self.options.config_path)?;
        let armed = !matches!(
            self.state(),
            StateCode::Disabled | StateCode::Faulted | StateCode::EStopped
        );
        if needs_restart(&self.config, &new) {
            bail!(
                "reload refused: [plant], [bus], [sim] (and its plant file), [realtime], the control law and the period need a restart of ehsd"
            );
        }
        if new.controller != self.config.controller {
            // Before anything is handed over: a refusal leaves everything as it was.
            let theta = self.record.last.theta_meas_rad;
            check_controller(&new, if theta.is_finite() { theta } else { 0.0 })
                .context("reload refused")?;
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
            let t = requests::build_trajectory(&new)?;
            self.uploaded = None;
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

/// Whether `new` changes what only a restart may change: the plant, the bus, the
/// simulated joint, the real-time settings, the control law or the period.
fn needs_restart(old: &Config, new: &Config) -> bool {
    new.realtime != old.realtime
        || new.bus != old.bus
        || new.plant != old.plant
        || new.sim != old.sim
        || new.controller.kind != old.controller.kind
        || new.controller.period_s != old.controller.period_s
}
