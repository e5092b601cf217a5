//! The control core: what the real-time thread does each period for one joint,
//! allocation-free, one file per phase in the order of [`Core::cycle_checked`]: operator
//! commands and updates (`commands`, taken by the loop before the period), the bus drain
//! into the inbox (`inbox`), the input checks (`inputs`), the law and its checks (`law`,
//! on the reference kept in `reference`), the safety machine's decision and the frames
//! sent (`output`), the record (`record`). A mid-period [`Core::estop_check`] bounds the
//! e-stop latency to half a period. Several joints run their cores in one period through
//! [`Joints`](crate::joints::Joints), phase by phase, with one stop for all: the one orchestration of the
//! phases (`crate::joints`), which a single core's [`Core::cycle`] runs on itself.
//!
//! The period is a pipeline of values: each phase takes what the one before returned and
//! returns its own (`Inputs` → `LawOutput` → `Decision` → [`CycleRecord`], carried by a
//! `Step`). The first fault found in a period is the one kept (the input checks in their
//! order, then the law's, which run only when the inputs found none) and takes effect in
//! the same period's command. [`Core`] keeps only what a later period needs.
//!
//! The core works in joint coordinates (flexion positive): the sensor's raw angle is
//! mapped by the joint's [`Mounting`] once, as the frame comes in; the load pressure and
//! the valve current by its sign.
//!
//! Time is a [`Duration`] since the loop's first reading of its control clock (the
//! crate's docs say why); seconds as `f64` only where a real number is consumed.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ehs_can::CanBus;
use ehs_control::{Controller, ControllerParams, build};
use ehs_link::ControllerLink;
use ehs_model::{Mounting, PlantParams};
use ehs_rt::SharedF64;
use ehs_safety::{Fault, FaultKind, Limits, Machine, MachineParams, SafetyParams, State};
use ehs_trajectory::{RefSample, Trajectory};

use crate::joints;
use crate::telemetry::CycleRecord;

mod codes;
mod commands;
mod inbox;
mod inputs;
mod law;
mod output;
mod record;
mod reference;
#[cfg(test)]
mod tests;

pub use codes::wire_fault_code;
pub use commands::{CoreRefusal, UpdateRefusal};
use inbox::Inbox;
use inputs::{Inputs, SensorState};
use law::LawOutput;
use output::Decision;
use reference::Reference;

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
    /// How the joint's actuator is mounted: its sensor's raw angle to joint coordinates,
    /// the valve current's and the load pressure's sign.
    pub mounting: Mounting,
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
            mounting: Mounting::default(),
        }
    }

    /// The core's settings for `joint` of the daemon's configuration: its own model,
    /// gains, limits, blend and mounting; the period and `[safety]` common to all.
    pub fn for_joint(config: &ehs_config::Config, joint: &ehs_config::JointConfig) -> Self {
        Self {
            period_s: config.controller.period_s,
            plant: joint.plant.clone(),
            controller: joint.controller.clone(),
            limits: joint.limits.si(),
            safety: config.safety.clone(),
            blend_s: joint.reference.blend_s,
            mounting: joint.mounting,
        }
    }
}

/// The safety machine's settings: `safety`'s arming count and ramp at the control period
/// `period_s` (s). Both the core's construction and an update of `[safety]` build them here.
fn machine_params(safety: &SafetyParams, period_s: f64) -> MachineParams {
    MachineParams {
        arm_valid_frames: safety.arm_valid_frames,
        ramp_s: safety.ramp_s,
        period_s,
    }
}

/// Per-period timing, measured by the caller's timer.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// This period's start on the control clock, since the loop's first reading of it.
    pub now: Duration,
    /// Wake-up latency on the wall clock.
    pub latency: Duration,
    /// Execution time of the previous period on the wall clock.
    pub exec: Duration,
    /// Consecutive missed deadlines up to this period.
    pub consecutive_overruns: u32,
    /// Periods that overran their deadline since start (the summary's `overruns`).
    pub overruns: u64,
}

/// The bounds fixed at construction: the protocol's timeouts and the deadline fault's
/// count.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    /// No usable sensor frame for longer is a timeout; older data never energises.
    sensor_timeout: Duration,
    /// Our heartbeat's period.
    heartbeat_period: Duration,
    /// No joint heartbeat for longer is a lost joint.
    heartbeat_timeout: Duration,
    /// Consecutive missed deadlines that are a fault.
    max_overruns: u32,
}

/// The control core. Its fields are what survives from one period to the next; what a
/// period computes travels in the phases' values.
pub struct Core<B: CanBus> {
    /// The protocol endpoint and its bus (receivers, alive counters, the joint's newest
    /// heartbeat).
    link: ControllerLink<B>,
    /// The law, with its predictor's and estimator's state.
    controller: Box<dyn Controller>,
    /// The safety state machine.
    machine: Machine,
    /// The settings (an update swaps its parts).
    cfg: CoreConfig,
    /// Timeouts and the overrun bound.
    bounds: Bounds,
    /// The reference: trajectory, blend under way, hold target, delayed references.
    reference: Reference,
    /// The newest valid sensor frame, when it came, the corrupt-frame streak.
    sensor: SensorState,
    /// What the mid-period drain found, for the next period.
    inbox: Inbox,
    /// The current last commanded, A (the limiter's and the ramp's start).
    applied_a: f64,
    /// When our last heartbeat went out (none yet: the first period sends one).
    last_heartbeat: Option<Duration>,
    /// The latched fault already announced by an emergency frame.
    reported_fault: Option<Fault>,
    /// The operator's e-stop flag (set by other threads, taken here).
    estop_requested: Arc<AtomicBool>,
    /// Whether `Arm` is allowed (the start-up gate).
    arm_allowed: bool,
    /// The simulated joint's true angle, rad (the sim backend and tests only; the
    /// record's `theta_true_rad`, never used by the control).
    truth: Option<Arc<SharedF64>>,
    /// Periods run.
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
        let us = |v: u32| Duration::from_micros(u64::from(v));
        let bounds = Bounds {
            sensor_timeout: us(timing.sensor_timeout_us),
            heartbeat_period: us(timing.heartbeat_period_us),
            heartbeat_timeout: us(timing.heartbeat_timeout_us),
            max_overruns,
        };
        Self {
            controller: build(&cfg.controller, &cfg.plant),
            machine: Machine::new(machine_params(&cfg.safety, cfg.period_s)),
            bounds,
            reference: Reference::new(trajectory, &cfg),
            sensor: SensorState::default(),
            inbox: Inbox::default(),
            applied_a: 0.0,
            last_heartbeat: None,
            reported_fault: None,
            estop_requested,
            arm_allowed: true,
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

    /// Runs one period (as the only joint: [`Joints::cycle_checked`](joints::Joints::cycle_checked) on
    /// this core alone).
    pub fn cycle(&mut self, timing: Timing) -> CycleRecord {
        self.cycle_checked(timing, || Duration::ZERO)
    }

    /// Runs one period as the only joint: [`Joints::cycle_checked`](joints::Joints::cycle_checked)
    /// on this core alone, whose docs give the phases; `elapsed` is the control time since the period read
    /// the bus, asked just before an energising command goes out.
    pub fn cycle_checked(
        &mut self,
        timing: Timing,
        elapsed: impl FnOnce() -> Duration,
    ) -> CycleRecord {
        let mut record = CycleRecord::default();
        joints::period(
            std::slice::from_mut(self),
            &timing,
            elapsed,
            || 0,
            |r| record = r,
        );
        record
    }

    /// Phase 8 as the only joint ([`Joints::estop_check`](joints::Joints::estop_check) on this
    /// core alone): an
    /// operator e-stop request or an engaged e-stop frame stops the valve now instead of
    /// at the next period. Returns true if it stopped.
    pub fn estop_check(&mut self, now: Duration) -> bool {
        joints::estop_check(std::slice::from_mut(self), now)
    }

    /// Phases 2 to 4 of a period: the bus drained, the inputs checked, the law run.
    pub(crate) fn sense(&mut self, timing: &Timing) -> Step {
        self.cycle += 1;
        let inbox = self.take_inbox(timing.now);
        let inputs = self.check_inputs(&inbox, timing);
        let law = self.control(timing.now, &inputs);
        Step {
            inputs,
            law,
            ..Step::default()
        }
    }

    /// Takes the operator's e-stop flag (set by other threads): whether it was set.
    pub(crate) fn take_estop_request(&self) -> bool {
        self.estop_requested.swap(false, Ordering::AcqRel)
    }

    /// Whether the safety machine has latched a fault or an e-stop.
    pub(crate) fn latched(&self) -> bool {
        self.machine.state().latched().is_some()
    }

    /// Latches an e-stop of `kind` (category 0).
    pub(crate) fn estop(&mut self, kind: FaultKind) {
        self.impose(Fault::new(kind, f64::NAN));
    }

    /// Reports `fault` to the safety machine (as from the current last commanded);
    /// whether it took effect.
    pub(crate) fn impose(&mut self, fault: Fault) -> bool {
        self.machine.fault(fault, self.applied_a)
    }
}

/// One joint's period under way: what its phases found, for the phases after (the
/// decision once [`Core::drive`] has made it).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Step {
    /// Phase 3's measurement and fault.
    inputs: Inputs,
    /// Phase 4's current, fault and hold.
    law: LawOutput,
    /// Whether the command, as the machine stands after latching, would energise.
    energise: bool,
    /// What the valve gets.
    decision: Decision,
}
