//! The reference the law follows, kept between periods: the trajectory, the blend under
//! way since the last start, the hold target at a soft limit, and the references of the
//! last dead time (the tracking check compares the delayed measurement with them).

use std::time::Duration;

use ehs_model::DeadTime;
use ehs_safety::State;
use ehs_trajectory::{Blend, RefSample, Trajectory};

use super::{CoreConfig, SharedTrajectory};

/// The reference's state between periods.
pub(super) struct Reference {
    /// The trajectory for the next start (an update swaps it).
    pub(super) trajectory: SharedTrajectory,
    /// The blend from the measured angle into the trajectory, from a start until the
    /// joint stops.
    pub(super) active: Option<Blend<SharedTrajectory>>,
    /// When the last start was (control time): the blend's time zero.
    started_at: Duration,
    /// Where the joint is held at a soft limit (set as the hold begins).
    hold: RefSample,
    /// The references of the last dead time, rad.
    history: DeadTime<f64>,
    /// The reference of the last period that ran the law (every later record's, until
    /// the law runs again).
    pub(super) last: RefSample,
}

impl Reference {
    /// Nothing under way; the history as long as `cfg`'s dead time. Allocates.
    pub(super) fn new(trajectory: SharedTrajectory, cfg: &CoreConfig) -> Self {
        Self {
            trajectory,
            active: None,
            started_at: Duration::ZERO,
            hold: RefSample::default(),
            history: DeadTime::from_seconds(cfg.plant.dead_time_s, cfg.period_s, 0.0),
            last: RefSample::default(),
        }
    }

    /// Starts `blend` at `now` from the measured angle `theta_rad` (a bumpless start: the
    /// history is as if the joint had rested there).
    pub(super) fn start(&mut self, blend: Blend<SharedTrajectory>, theta_rad: f64, now: Duration) {
        self.history.fill(theta_rad);
        self.active = Some(blend);
        self.started_at = now;
    }

    /// Holds at `at` from now on (until the joint stops).
    pub(super) fn hold_at(&mut self, at: RefSample) {
        self.hold = at;
    }

    /// The reference at `now` in `state`: the hold target while holding, else the blend
    /// (at rest at `theta_meas_rad` if none is under way).
    pub(super) fn sample(&self, state: State, now: Duration, theta_meas_rad: f64) -> RefSample {
        match (state, &self.active) {
            (State::Holding, _) => self.hold,
            (_, Some(blend)) => blend.sample(now.saturating_sub(self.started_at).as_secs_f64()),
            (_, None) => RefSample::at_rest(theta_meas_rad),
        }
    }

    /// Records `r` as this period's reference; the reference one dead time ago, rad.
    pub(super) fn drive(&mut self, r: RefSample) -> f64 {
        self.last = r;
        self.history.push(r.pos_rad)
    }
}
