//! The control core: what the real-time thread does each period, allocation-free.
//!
//! Order within a period: apply operator commands; drain the bus; validate the sensor
//! frame (protocol class, age, plausibility, joint status, bus state, e-stop frames);
//! run the SMC-SP law on the trajectory; check predictor divergence, tracking error and
//! trip limits; let the safety machine decide what the valve gets; saturate the current
//! (limit and slew); send the valve command. Faults found in a period take effect in the
//! same period's command. A mid-period [`Core::estop_check`] bounds the e-stop latency to
//! half a period.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ehs_can::CanBus;
use ehs_control::{Controller, ControllerParams, Measurement, build};
use ehs_link::ControllerLink;
use ehs_model::{DeadTime, PlantParams};
use ehs_protocol::{EStopCause, FaultCode, SensorFrame, ValveMode};
use ehs_safety::{
    Fault, FaultKind, Limits, Machine, MachineParams, Refusal, Request, SafetyParams, State,
};
use ehs_trajectory::{Blend, RefSample, Trajectory};

use crate::telemetry::CycleRecord;

mod codes;
mod inputs;
mod law;

pub use codes::wire_fault_code;
use codes::{fault_data, node_state, state_code};

/// A trajectory shared between the supervisor (which builds and finally frees it) and
/// the control thread (which samples it): cloning it never allocates.
#[derive(Clone)]
pub struct SharedTrajectory(pub Arc<dyn Trajectory>);

impl Trajectory for SharedTrajectory {
    fn sample(&self, t_s: f64) -> RefSample {
        self.0.sample(t_s)
    }

    fn nominal_duration_s(&self) -> f64 {
        self.0.nominal_duration_s()
    }
}

/// An operator command for the control thread.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// Arm (count valid frames).
    Arm,
    /// Start the trajectory from the measured position.
    Start,
    /// Controlled stop.
    Stop,
    /// Clear a latched fault (never re-energises).
    Reset,
    /// Emergency stop (category 0).
    EStop,
}

/// What the core needs to know, in SI units; built once off the control thread.
#[derive(Clone, Debug)]
pub struct CoreConfig {
    /// Control period, s.
    pub period_s: f64,
    /// Nominal plant; its `dead_time_s` is the delay the predictor compensates.
    pub plant: PlantParams,
    /// Control law, gains, predictor, estimator.
    pub controller: ControllerParams,
    /// Trip limits, soft band, current limiter.
    pub limits: Limits,
    /// Monitoring bounds.
    pub safety: SafetyParams,
    /// Smooth start from the measured angle, s.
    pub blend_s: f64,
}

impl CoreConfig {
    /// The core's settings from the daemon's configuration (the controller's model is
    /// `[plant]`, whatever the simulated joint is).
    pub fn from_config(config: &ehs_config::Config) -> Self {
        Self {
            period_s: config.controller.period_s,
            plant: config.plant.clone(),
            controller: config.controller.clone(),
            limits: config.limits.si(),
            safety: config.safety.clone(),
            blend_s: config.reference.blend_s,
        }
    }
}

/// Per-period timing, measured by the caller's timer.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// Monotonic time of this period's wake-up, s.
    pub now_s: f64,
    /// Wake-up latency, s.
    pub latency_s: f64,
    /// Execution time of the previous period, s.
    pub exec_s: f64,
    /// Consecutive overruns up to this period.
    pub consecutive_overruns: u32,
}

/// The control core.
pub struct Core<B: CanBus> {
    link: ControllerLink<B>,
    controller: Box<dyn Controller>,
    machine: Machine,
    cfg: CoreConfig,
    max_overruns: u32,
    sensor_timeout_s: f64,
    heartbeat_period_s: f64,
    heartbeat_timeout_s: f64,
    trajectory: SharedTrajectory,
    active: Option<Blend<SharedTrajectory>>,
    started_at_s: f64,
    hold_ref: RefSample,
    ref_history: DeadTime<f64>,
    sensor: Option<SensorFrame>,
    sensor_at_s: Option<f64>,
    early_sensor: Option<SensorFrame>,
    early_rejected: usize,
    last_theta_rad: Option<f64>,
    corrupt_streak: u32,
    applied_a: f64,
    last_reference: RefSample,
    last_heartbeat_s: f64,
    reported_fault: Option<Fault>,
    estop_requested: Arc<AtomicBool>,
    arm_allowed: bool,
    /// Displacement per radian A1*R of the nominal plant, m^3/rad (torque from P_L).
    a1r_m3_rad: f64,
    cycle: u64,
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

impl<B: CanBus> Core<B> {
    /// A core in `Disabled`. Allocates (controller, histories): call before the
    /// control thread enters its loop.
    pub fn new(
        link: ControllerLink<B>,
        cfg: CoreConfig,
        trajectory: SharedTrajectory,
        max_overruns: u32,
        estop_requested: Arc<AtomicBool>,
    ) -> Self {
        let timing = link.config().timing;
        let us = |v: u32| f64::from(v) * 1e-6;
        let machine = Machine::new(MachineParams {
            arm_valid_frames: cfg.safety.arm_valid_frames,
            ramp_s: cfg.safety.ramp_s,
            period_s: cfg.period_s,
        });
        Self {
            controller: build(&cfg.controller, &cfg.plant),
            machine,
            max_overruns,
            sensor_timeout_s: us(timing.sensor_timeout_us),
            heartbeat_period_s: us(timing.heartbeat_period_us),
            heartbeat_timeout_s: us(timing.heartbeat_timeout_us),
            trajectory,
            active: None,
            started_at_s: 0.0,
            hold_ref: RefSample::default(),
            ref_history: DeadTime::from_seconds(cfg.plant.dead_time_s, cfg.period_s, 0.0),
            sensor: None,
            sensor_at_s: None,
            early_sensor: None,
            early_rejected: 0,
            last_theta_rad: None,
            corrupt_streak: 0,
            applied_a: 0.0,
            last_reference: RefSample::default(),
            last_heartbeat_s: f64::NEG_INFINITY,
            reported_fault: None,
            estop_requested,
            arm_allowed: true,
            a1r_m3_rad: cfg.plant.piston_area_m2() * cfg.plant.R,
            cycle: 0,
            link,
            cfg,
        }
    }

    /// Whether `Arm` is allowed (false after a failed start-up gate under `refuse`).
    pub fn set_arm_allowed(&mut self, allowed: bool) {
        self.arm_allowed = allowed;
    }

    /// The safety state.
    pub fn state(&self) -> State {
        self.machine.state()
    }

    /// The link (counters, bus).
    pub fn link(&self) -> &ControllerLink<B> {
        &self.link
    }

    /// The link, mutably.
    pub fn link_mut(&mut self) -> &mut ControllerLink<B> {
        &mut self.link
    }

    /// Applies an operator command at `now_s`.
    pub fn command(&mut self, cmd: Command, now_s: f64) -> Result<(), CoreRefusal> {
        let request = match cmd {
            Command::EStop => {
                self.machine.fault(
                    Fault::new(FaultKind::EStopOperator, f64::NAN),
                    self.applied_a,
                );
                return Ok(());
            }
            Command::Arm if !self.arm_allowed => return Err(CoreRefusal::GateRefused),
            Command::Arm => Request::Arm,
            Command::Stop => Request::Stop,
            Command::Reset => Request::Reset,
            Command::Start => Request::Start,
        };
        if request == Request::Start {
            let theta = self
                .fresh_angle(now_s)
                .ok_or(CoreRefusal::NotAtAValidPosition)?;
            if self.cfg.limits.outside_soft_band(theta) {
                return Err(CoreRefusal::NotAtAValidPosition);
            }
            let blend = Blend::new(theta, self.cfg.blend_s, self.trajectory.clone())
                .map_err(|_| CoreRefusal::NotAtAValidPosition)?;
            self.machine
                .request(request, self.applied_a)
                .map_err(CoreRefusal::Safety)?;
            // Bumpless start: re-seed estimator and predictor from the measurement.
            let pl = self.sensor.and_then(|s| self.load_pressure(&s));
            self.controller.reset(&Measurement {
                theta_rad: theta,
                pl_pa: pl,
                applied_current_a: 0.0,
            });
            self.ref_history.fill(theta);
            self.active = Some(blend);
            self.started_at_s = now_s;
            return Ok(());
        }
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

    /// Replaces the trajectory used by the next `Start`; returns the previous one so
    /// that the caller frees it off the control thread. Refused while driving the valve.
    pub fn set_trajectory(
        &mut self,
        trajectory: SharedTrajectory,
    ) -> Result<SharedTrajectory, SharedTrajectory> {
        if matches!(
            self.machine.state(),
            State::Running | State::Holding | State::Stopping { .. }
        ) {
            return Err(trajectory);
        }
        self.active = None;
        Ok(std::mem::replace(&mut self.trajectory, trajectory))
    }

    /// Swaps in new trip limits and monitoring bounds (`update` gets the old ones back,
    /// for freeing off the control thread). Refused (false, nothing changed) while the
    /// machine is active: limits change only while the valve cannot be driven.
    pub fn set_safety(&mut self, limits: &mut Limits, safety: &mut SafetyParams) -> bool {
        let params = MachineParams {
            arm_valid_frames: safety.arm_valid_frames,
            ramp_s: safety.ramp_s,
            period_s: self.cfg.period_s,
        };
        if !self.machine.set_params(params) {
            return false;
        }
        std::mem::swap(&mut self.cfg.limits, limits);
        std::mem::swap(&mut self.cfg.safety, safety);
        true
    }

    /// Applies new gains and filter settings at the next period.
    pub fn retune(&mut self, params: &ControllerParams) {
        self.controller.retune(params);
        self.cfg.controller = params.clone();
    }

    /// Mid-period check: an operator e-stop request or an engaged e-stop frame stops
    /// the valve now instead of at the next period. Returns true if it stopped.
    pub fn estop_check(&mut self, now_s: f64) -> bool {
        let requested = self.estop_requested.swap(false, Ordering::AcqRel);
        let poll = self.link.poll(Duration::from_secs_f64(now_s.max(0.0)));
        if poll.sensor.is_some() {
            // Validated and counted by the next period, as if it had arrived then.
            self.early_sensor = poll.sensor;
        }
        self.early_rejected += poll.rejected;
        let bus = poll.estop.filter(|e| e.engaged).is_some();
        if !requested && !bus {
            return false;
        }
        let kind = if requested {
            FaultKind::EStopOperator
        } else {
            FaultKind::EStopBus
        };
        let already = self.machine.state().latched().is_some();
        self.machine
            .fault(Fault::new(kind, f64::NAN), self.applied_a);
        if !already {
            self.send(0.0, ValveMode::Disabled);
        }
        true
    }

    /// The measured angle if the newest sensor frame is fresh and has one.
    fn fresh_angle(&self, now_s: f64) -> Option<f64> {
        let at = self.sensor_at_s?;
        if now_s - at > self.sensor_timeout_s {
            return None;
        }
        self.sensor?.angle_rad
    }

    fn send(&mut self, current_a: f64, mode: ValveMode) {
        let state = node_state(&self.machine.state());
        // A refused send shows up as a missing command at the valve node, whose
        // deadman then de-energises: the safe outcome. Bus faults are read from
        // the bus state each period.
        let _ = self.link.send_command(current_a, mode, state);
        self.applied_a = current_a;
    }

    /// Runs one period.
    pub fn cycle(&mut self, timing: Timing) -> CycleRecord {
        self.cycle_checked(timing, || 0.0)
    }

    /// Runs one period; `elapsed_s` (seconds since this period read the bus) is asked
    /// just before an energising command goes out. A command computed from data older
    /// than the sensor timeout (the thread was preempted, or the process stopped, between
    /// reading and sending) is stale: the period becomes a deadline fault (category 0)
    /// and the valve gets zero instead.
    pub fn cycle_checked(
        &mut self,
        timing: Timing,
        elapsed_s: impl FnOnce() -> f64,
    ) -> CycleRecord {
        let now = timing.now_s;
        self.cycle += 1;
        if self.estop_requested.swap(false, Ordering::AcqRel) {
            self.machine.fault(
                Fault::new(FaultKind::EStopOperator, f64::NAN),
                self.applied_a,
            );
        }
        let mut poll = self.link.poll(Duration::from_secs_f64(now.max(0.0)));
        poll.sensor = poll.sensor.or(self.early_sensor.take());
        poll.rejected += std::mem::take(&mut self.early_rejected);
        let mut fault: Option<Fault> = None;
        let sensor_age = self.check_inputs(&poll, &timing, &mut fault);
        let theta_meas = self.sensor.and_then(|s| s.angle_rad).unwrap_or(f64::NAN);
        let pl = self.sensor.and_then(|s| self.load_pressure(&s));
        let desired = self.control(now, theta_meas, pl, &mut fault);
        if let Some(f) = fault {
            self.machine.fault(f, self.applied_a);
        }
        let (current, mode) = self.valve_output(desired, &timing, elapsed_s);
        if mode != ValveMode::Active {
            self.active = self
                .active
                .take()
                .filter(|_| self.machine.state().is_active());
        }
        self.send(current, mode);
        self.housekeeping(now);

        let state = self.machine.state();
        CycleRecord {
            cycle: self.cycle,
            t_s: now,
            state: state_code(&state),
            fault_code: state.latched().map_or(0, |f| f.kind.code()),
            fault_value: state.latched().map_or(f64::NAN, |f| f.value),
            theta_meas_rad: theta_meas,
            theta_true_rad: f64::NAN,
            theta_used_rad: self.controller.state_used().theta_rad,
            ref_rad: self.last_reference.pos_rad,
            current_a: current,
            pl_pa: pl.unwrap_or(f64::NAN),
            divergence_rad: self.controller.divergence().theta_rad,
            estimates: self.controller.estimates().into(),
            sensor_age_s: sensor_age,
            latency_s: timing.latency_s,
            exec_s: timing.exec_s,
            overruns: timing.consecutive_overruns,
            rejected_frames: u32::try_from(self.link.rx_totals().bad_crc).unwrap_or(u32::MAX),
        }
    }

    /// Heartbeat at its period; one emergency frame (and, for e-stops, one e-stop
    /// frame) when a fault latches.
    fn housekeeping(&mut self, now: f64) {
        let state = self.machine.state();
        let latched = state.latched();
        if latched.is_some() && self.reported_fault.is_none() {
            self.reported_fault = latched;
            if let Some(f) = latched {
                let _ = self
                    .link
                    .send_emergency(wire_fault_code(f.kind), fault_data(f.kind.code()));
                if f.kind == FaultKind::EStopOperator {
                    let _ = self.link.send_estop(EStopCause::OperatorRequest, true);
                }
            }
        }
        if now - self.last_heartbeat_s >= self.heartbeat_period_s {
            self.last_heartbeat_s = now;
            let code = latched.map_or(FaultCode::NONE, |f| wire_fault_code(f.kind));
            let _ = self.link.send_heartbeat(node_state(&state), code);
        }
    }
}
