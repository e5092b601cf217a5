//! Operator commands (arm, start, stop, reset, e-stop) and the updates the supervisor
//! hands over (trajectory, limits, gains), applied by the loop before the period runs.

use std::time::Duration;

use ehs_can::CanBus;
use ehs_control::{ControllerParams, Measurement};
use ehs_protocol::EStopCause;
use ehs_safety::{FaultKind, Refusal, Request, State};
use ehs_trajectory::Blend;

use super::{Command, Core, SharedTrajectory, machine_params};
use crate::rt::JointUpdate;

/// Why the control thread refused an [`Update`](crate::rt::Update) (it applied none of it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpdateRefusal {
    /// New limits or safety bounds while the joint is armed or moving.
    SafetyWhileActive,
    /// A new trajectory while the joint runs, holds or stops under control.
    TrajectoryWhileMoving,
    /// The update's settings are for another number of joints than the loop runs.
    JointCount {
        /// Joints the loop runs.
        expected: usize,
        /// Joints the update has settings for.
        got: usize,
    },
}

impl std::fmt::Display for UpdateRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::SafetyWhileActive => f.write_str(
                "[limits] and [safety] change only while the joint is disabled, faulted or e-stopped",
            ),
            Self::TrajectoryWhileMoving => f.write_str(
                "the trajectory changes only while the joint is not running, holding or stopping",
            ),
            Self::JointCount { expected, got } => write!(
                f,
                "the update has settings for {got} joints, the loop runs {expected}"
            ),
        }
    }
}

/// What a [`Core`] can be asked that it refuses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoreRefusal {
    /// The safety machine refused the request.
    Safety(Refusal),
    /// Start refused: the measured angle is outside the soft band or unknown.
    NotAtAValidPosition,
    /// Arm refused: the real-time start-up gate failed and the policy is `refuse`.
    GateRefused,
}

impl std::fmt::Display for CoreRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Safety(r) => r.fmt(f),
            Self::NotAtAValidPosition => {
                write!(f, "start refused: no valid angle inside the soft limits")
            }
            Self::GateRefused => write!(
                f,
                "arm refused: the real-time start-up gate failed (see the start-up report; \
                 [realtime] on_gate_failure = \"degraded\" allows arming on a bench)"
            ),
        }
    }
}

/// What a command does, checked and ready: applying it cannot be refused.
enum Plan {
    /// Latch an operator e-stop.
    EStop,
    /// Start: the blend from the measured angle `theta_rad`.
    Start {
        blend: Blend<SharedTrajectory>,
        theta_rad: f64,
    },
    /// Another request of the safety machine.
    Request(Request),
}

impl<B: CanBus> Core<B> {
    /// Applies an operator command at `now` (control time).
    pub fn command(&mut self, cmd: Command, now: Duration) -> Result<(), CoreRefusal> {
        match self.plan(cmd, now)? {
            Plan::EStop => self.estop(FaultKind::EStopOperator),
            Plan::Start { blend, theta_rad } => self.start(blend, theta_rad, now)?,
            Plan::Request(request) => self.request(request)?,
        }
        Ok(())
    }

    /// Whether [`command`](Self::command) would accept `cmd` at `now`, changing nothing
    /// (so that a command for several joints is refused whole before any applies it).
    pub fn check_command(&self, cmd: Command, now: Duration) -> Result<(), CoreRefusal> {
        self.plan(cmd, now).map(drop)
    }

    /// What `cmd` does at `now`, or why it is refused (asked of a copy of the safety
    /// machine: nothing changes).
    fn plan(&self, cmd: Command, now: Duration) -> Result<Plan, CoreRefusal> {
        let request = match cmd {
            Command::EStop => return Ok(Plan::EStop),
            Command::Arm if !self.arm_allowed => return Err(CoreRefusal::GateRefused),
            Command::Arm => Request::Arm,
            Command::Stop => Request::Stop,
            Command::Reset => Request::Reset,
            Command::Start => Request::Start,
        };
        let plan = if request == Request::Start {
            let theta_rad = self
                .fresh_angle(now)
                .ok_or(CoreRefusal::NotAtAValidPosition)?;
            if self.cfg.limits.outside_soft_band(theta_rad) {
                return Err(CoreRefusal::NotAtAValidPosition);
            }
            let blend = Blend::new(
                theta_rad,
                self.cfg.blend_s,
                self.reference.trajectory.clone(),
            )
            .map_err(|_| CoreRefusal::NotAtAValidPosition)?;
            Plan::Start { blend, theta_rad }
        } else {
            Plan::Request(request)
        };
        self.machine
            .clone()
            .request(request, self.applied_a)
            .map_err(CoreRefusal::Safety)?;
        Ok(plan)
    }

    /// Starts `blend` from the measured `theta_rad` at `now`: bumpless, the estimator
    /// and the predictor re-seeded from the measurement.
    fn start(
        &mut self,
        blend: Blend<SharedTrajectory>,
        theta_rad: f64,
        now: Duration,
    ) -> Result<(), CoreRefusal> {
        self.machine
            .request(Request::Start, self.applied_a)
            .map_err(CoreRefusal::Safety)?;
        let pl = self.sensor.frame.and_then(|s| self.load_pressure(&s));
        self.controller.reset(&Measurement {
            theta_rad,
            pl_pa: pl,
            applied_current_a: 0.0,
        });
        self.reference.start(blend, theta_rad, now);
        Ok(())
    }

    /// Arm, stop or reset.
    fn request(&mut self, request: Request) -> Result<(), CoreRefusal> {
        let latched = self.machine.state().latched();
        self.machine
            .request(request, self.applied_a)
            .map_err(CoreRefusal::Safety)?;
        if request == Request::Reset {
            self.reported_fault = None;
            if latched.is_some_and(|f| f.kind == FaultKind::EStopOperator) {
                // Release our e-stop request, so that the node's next fault reset
                // (sent while arming) may clear its e-stop latch. Releasing never
                // energises anything: the node stays off until an active command.
                let _ = self.link.send_estop(EStopCause::OperatorRequest, false);
            }
        }
        Ok(())
    }

    /// Whether [`apply`](Self::apply) would take `update`: limits and safety bounds
    /// change only while the joint is not active (a ramp or an arming count never
    /// changes under way), the trajectory only while it does not move under control.
    pub fn check_update(&self, update: &JointUpdate) -> Result<(), UpdateRefusal> {
        let state = self.machine.state();
        if update.safety.is_some() && state.is_active() {
            return Err(UpdateRefusal::SafetyWhileActive);
        }
        if update.trajectory.is_some()
            && matches!(
                state,
                State::Running | State::Holding | State::Stopping { .. }
            )
        {
            return Err(UpdateRefusal::TrajectoryWhileMoving);
        }
        Ok(())
    }

    /// Applies `update` whole, or refuses it whole (nothing changed; see
    /// [`check_update`](Self::check_update)). `update` gets back what it replaced, to be
    /// freed off the control thread.
    pub fn apply(&mut self, update: &mut JointUpdate) -> Result<(), UpdateRefusal> {
        self.check_update(update)?;
        if let Some(s) = &mut update.safety {
            let accepted = self
                .machine
                .set_params(machine_params(&s.safety, self.cfg.period_s));
            debug_assert!(accepted, "checked inactive above");
            std::mem::swap(&mut self.cfg.limits, &mut s.limits);
            std::mem::swap(&mut self.cfg.safety, &mut s.safety);
        }
        if let Some(params) = &mut update.controller {
            self.controller.retune(params);
            std::mem::swap(&mut self.cfg.controller, params);
        }
        if let Some((trajectory, blend_s)) = &mut update.trajectory {
            self.reference.active = None;
            std::mem::swap(&mut self.reference.trajectory, trajectory);
            std::mem::swap(&mut self.cfg.blend_s, blend_s);
        }
        Ok(())
    }

    /// Applies new gains and filter settings at the next period (a test's shortcut for
    /// an update with only `controller`; it allocates: not for the control thread).
    pub fn retune(&mut self, params: &ControllerParams) {
        self.controller.retune(params);
        self.cfg.controller = params.clone();
    }

    /// The measured angle if the newest sensor frame is fresh at `now` and has one.
    fn fresh_angle(&self, now: Duration) -> Option<f64> {
        let at = self.sensor.at?;
        if now.saturating_sub(at) > self.bounds.sensor_timeout {
            return None;
        }
        self.sensor.frame?.angle_rad
    }
}
