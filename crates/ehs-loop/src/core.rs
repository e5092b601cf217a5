//! The control core: what the real-time thread does each period, allocation-free, one
//! file per phase in the order of [`Core::cycle_checked`]: operator commands and updates
//! (`commands`, taken by the loop before the period), the bus drain into the inbox
//! (`inbox`), the input checks (`inputs`), the law and its checks (`law`), the safety
//! machine's decision and the frames sent (`output`), the record (`record`). Faults
//! found in a period take effect in the same period's command. A mid-period
//! [`Core::estop_check`] bounds the e-stop latency to half a period.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use ehs_can::CanBus;
use ehs_control::{Controller, ControllerParams, Measurement, build};
use ehs_link::ControllerLink;
use ehs_model::{DeadTime, PlantParams};
use ehs_protocol::{SensorFrame, ValveMode};
use ehs_rt::SharedF64;
use ehs_safety::{Fault, FaultKind, Limits, Machine, MachineParams, SafetyParams, State};
use ehs_trajectory::{Blend, RefSample, Trajectory};

use crate::telemetry::CycleRecord;

mod codes;
mod commands;
mod inbox;
mod inputs;
mod law;
mod output;
mod record;

pub use codes::wire_fault_code;
pub use commands::{CoreRefusal, UpdateRefusal};
use inbox::Inbox;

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
    /// Consecutive missed deadlines up to this period.
    pub consecutive_overruns: u32,
    /// Periods that overran their deadline since start (the summary's `overruns`).
    pub overruns: u64,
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
    inbox: Inbox,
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
    /// The simulated joint's true angle, rad (the sim backend and tests only; the
    /// record's `theta_true_rad`, never used by the control).
    truth: Option<Arc<SharedF64>>,
    cycle: u64,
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
            inbox: Inbox::default(),
            last_theta_rad: None,
            corrupt_streak: 0,
            applied_a: 0.0,
            last_reference: RefSample::default(),
            last_heartbeat_s: f64::NEG_INFINITY,
            reported_fault: None,
            estop_requested,
            arm_allowed: true,
            a1r_m3_rad: cfg.plant.piston_area_m2() * cfg.plant.R,
            truth: None,
            cycle: 0,
            link,
            cfg,
        }
    }

    /// Records the simulated joint's true angle from `truth` (which the simulation
    /// publishes) in every period's `theta_true_rad`: simulator truth for the telemetry,
    /// never seen by the control, and absent on a real joint.
    pub fn set_truth(&mut self, truth: Arc<SharedF64>) {
        self.truth = Some(truth);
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

    /// Runs one period.
    pub fn cycle(&mut self, timing: Timing) -> CycleRecord {
        self.cycle_checked(timing, || 0.0)
    }

    /// Runs one period; `elapsed_s` (seconds since this period read the bus) is asked
    /// just before an energising command goes out. A command computed from data older
    /// than the sensor timeout (the thread was preempted, or the process stopped, between
    /// reading and sending) is stale: the period becomes a deadline fault (category 0)
    /// and the valve gets zero instead. The phases in their order (docs/daemon.md):
    pub fn cycle_checked(
        &mut self,
        timing: Timing,
        elapsed_s: impl FnOnce() -> f64,
    ) -> CycleRecord {
        let now = timing.now_s;
        self.cycle += 1;
        // 1. The operator's e-stop flag (commands and updates came before the period).
        if self.estop_requested.swap(false, Ordering::AcqRel) {
            self.estop(FaultKind::EStopOperator);
        }
        // 2. Drain the bus.
        let inbox = self.take_inbox(now);
        // 3. Input checks (the first fault found is kept).
        let mut fault = None;
        let sensor_age_s = self.check_inputs(&inbox, &timing, &mut fault);
        // 4. The law and the checks that need it.
        let y = self.measurement();
        let desired = self.control(now, &y, &mut fault);
        // 5. What the safety machine lets the valve have.
        let (current, mode) = self.decide(fault, desired, &timing, elapsed_s);
        // 6. Valve command, heartbeat, emergency frames.
        self.send_outputs(current, mode, now);
        // 7. The record.
        self.record(&timing, &y, current, sensor_age_s)
    }

    /// Phase 8, the mid-period check: an operator e-stop request or an engaged e-stop
    /// frame stops the valve now instead of at the next period. Returns true if it
    /// stopped.
    pub fn estop_check(&mut self, now_s: f64) -> bool {
        let requested = self.estop_requested.swap(false, Ordering::AcqRel);
        let bus = self.take_estop_frame(now_s);
        if !requested && !bus {
            return false;
        }
        let already = self.machine.state().latched().is_some();
        self.estop(if requested {
            FaultKind::EStopOperator
        } else {
            FaultKind::EStopBus
        });
        if !already {
            self.send(0.0, ValveMode::Disabled);
        }
        true
    }

    /// Latches an e-stop of `kind` (category 0).
    fn estop(&mut self, kind: FaultKind) {
        self.machine
            .fault(Fault::new(kind, f64::NAN), self.applied_a);
    }

    /// This period's measurement: the newest valid sensor frame's angle (NaN before the
    /// first) and load pressure, and the current last applied.
    fn measurement(&self) -> Measurement {
        Measurement {
            theta_rad: self.sensor.and_then(|s| s.angle_rad).unwrap_or(f64::NAN),
            pl_pa: self.sensor.and_then(|s| self.load_pressure(&s)),
            applied_current_a: self.applied_a,
        }
    }
}
