//! A minimal stand-in for the controller daemon's 1 kHz cycle, to close the
//! loop around the simulated node (in-process on the memory bus, or from a
//! vcan test): SMC-SP (or the configured law) tracking the configured
//! reference, over a [`ControllerLink`]. It is not `ehsd`: it has no
//! arming sequence, limits or supervisor, only the stops below.

use std::time::Duration;

use ehs_can::CanBus;
use ehs_config::Config;
use ehs_control::{Controller, Measurement, build};
use ehs_link::{ControllerLink, LinkError};
use ehs_protocol::{FaultCode, NodeState, ProtocolConfig, SensorFrame, ValveMode};
use ehs_trajectory::{RefSample, Trajectory, TrajectoryError};

/// What one cycle did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cycle {
    /// Trajectory time, s (`None` before the loop started).
    pub t_s: Option<f64>,
    /// The reference angle, rad.
    pub ref_rad: f64,
    /// The angle the law received (delayed), rad.
    pub measured_rad: Option<f64>,
    /// The current commanded, A.
    pub current_a: f64,
}

/// Counts of the controller's work.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ControllerStats {
    /// Cycles run.
    pub cycles: u64,
    /// Active commands sent.
    pub active_commands: u64,
    /// Frames the link could not send.
    pub send_errors: u64,
    /// The first send error.
    pub first_send_error: Option<LinkError>,
}

/// The closed loop's controller side. Starts (bumplessly, from the first
/// usable sensor frame) and then tracks the reference; a stale sensor frame
/// (older than the sensor timeout), an invalid angle, a fault bit or an
/// e-stop stops it for good: Disabled commands, `Fault` state.
pub struct LoopController {
    law: Box<dyn Controller>,
    trajectory: Box<dyn Trajectory>,
    eta: f64,
    limit_a: f64,
    sensor_timeout: Duration,
    heartbeat_period: Duration,
    next_heartbeat: Duration,
    started_at: Option<Duration>,
    state: NodeState,
    fault: FaultCode,
    applied_a: f64,
    stats: ControllerStats,
}

impl LoopController {
    /// The law, nominal plant and reference of `config`; timing from `cfg`.
    /// Allocates here, never in [`cycle`](Self::cycle).
    pub fn new(config: &Config, cfg: &ProtocolConfig) -> Result<Self, TrajectoryError> {
        let trajectory = config
            .reference
            .trajectory
            .build_within(&config.reference, &config.path_limits())?;
        Ok(Self {
            law: build(&config.controller, &config.plant),
            trajectory,
            eta: config.plant.eta,
            limit_a: config.plant.current_limit.min(cfg.rated_current_a),
            sensor_timeout: Duration::from_micros(u64::from(cfg.timing.sensor_timeout_us)),
            heartbeat_period: Duration::from_micros(u64::from(cfg.timing.heartbeat_period_us)),
            next_heartbeat: Duration::ZERO,
            started_at: None,
            state: NodeState::Disarmed,
            fault: FaultCode::NONE,
            applied_a: 0.0,
            stats: ControllerStats::default(),
        })
    }

    /// One control period at monotonic time `now`: poll, compute, send.
    pub fn cycle<B: CanBus>(&mut self, link: &mut ControllerLink<B>, now: Duration) -> Cycle {
        self.stats.cycles += 1;
        let poll = link.poll(now);
        if poll.estop.is_some_and(|e| e.engaged) {
            self.stop(FaultCode::CTRL_ESTOP);
        }
        let sensor = link.latest_sensor();
        let measurement = sensor.map(|s| (s.received_at, s.value));
        let mut out = Cycle {
            t_s: None,
            ref_rad: 0.0,
            measured_rad: sensor.and_then(|s| s.value.angle_rad),
            current_a: 0.0,
        };
        if matches!(self.state, NodeState::Disarmed | NodeState::Running) {
            match measurement.map(|(at, s)| self.measurement(now, at, &s)) {
                Some(Ok(y)) => {
                    let started_at = match self.started_at {
                        Some(at) => at,
                        None => {
                            self.law.reset(&y);
                            self.state = NodeState::Running;
                            *self.started_at.insert(now)
                        }
                    };
                    let t_s = now.saturating_sub(started_at).as_secs_f64();
                    let r = self.trajectory.sample(t_s);
                    out.t_s = Some(t_s);
                    out.ref_rad = r.pos_rad;
                    out.current_a = self.control(&y, &r);
                }
                Some(Err(fault)) if self.state == NodeState::Running => self.stop(fault),
                // Not started: wait for a usable frame.
                Some(Err(_)) | None => {}
            }
        }
        let sent = if self.state == NodeState::Running {
            self.stats.active_commands += 1;
            link.send_command(out.current_a, ValveMode::Active, NodeState::Running)
        } else {
            out.current_a = 0.0;
            link.send_command(0.0, ValveMode::Disabled, self.state)
        };
        self.applied_a = out.current_a;
        self.note(sent);
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + self.heartbeat_period;
            let sent = link.send_heartbeat(self.state, self.fault);
            self.note(sent);
        }
        out
    }

    /// The controller's state (`Disarmed`, `Running` or `Fault`).
    pub fn state(&self) -> NodeState {
        self.state
    }

    /// Why it stopped (`NONE` while it runs).
    pub fn fault(&self) -> FaultCode {
        self.fault
    }

    /// Counts of its work.
    pub fn stats(&self) -> ControllerStats {
        self.stats
    }

    /// The reference it tracks.
    pub fn trajectory(&self) -> &dyn Trajectory {
        self.trajectory.as_ref()
    }

    fn measurement(
        &self,
        now: Duration,
        received_at: Duration,
        s: &SensorFrame,
    ) -> Result<Measurement, FaultCode> {
        if now.saturating_sub(received_at) > self.sensor_timeout {
            return Err(FaultCode::CTRL_SENSOR_TIMEOUT);
        }
        let st = s.status;
        if st.deadman_latched || st.angle_fault || st.pressure_fault || st.valve_fault {
            return Err(FaultCode::CTRL_SENSOR_IMPLAUSIBLE);
        }
        let theta_rad = s.angle_rad.ok_or(FaultCode::CTRL_SENSOR_IMPLAUSIBLE)?;
        let pl_pa = match (s.p1_pa, s.p2_pa) {
            (Some(p1), Some(p2)) => Some(p1 - self.eta * p2),
            _ => None,
        };
        Ok(Measurement {
            theta_rad,
            pl_pa,
            applied_current_a: self.applied_a,
        })
    }

    fn control(&mut self, y: &Measurement, r: &RefSample) -> f64 {
        let u = self.law.step(y, r);
        if u.is_finite() {
            u.clamp(-self.limit_a, self.limit_a)
        } else {
            self.stop(FaultCode::CTRL_LIMIT_TRIP);
            0.0
        }
    }

    fn stop(&mut self, fault: FaultCode) {
        if self.state != NodeState::Fault {
            self.state = NodeState::Fault;
            self.fault = fault;
        }
    }

    fn note(&mut self, sent: Result<(), LinkError>) {
        if let Err(error) = sent {
            self.stats.send_errors += 1;
            self.stats.first_send_error.get_or_insert(error);
        }
    }
}
