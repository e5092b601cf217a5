//! A deterministic in-process rig: the control core and the simulated joint node
//! (`ehs_node`'s `JointNode`, the node of the sim backend and of `ehs-node`) on a memory
//! bus, stepped period by period (no real time), for the core's tests; what the real
//! node does not do on cue goes through an injection layer on the bus ([`inject`]). Its
//! modules run the whole control loop: on simulated time on the test's thread
//! ([`stepped`]), or on a real thread paced by a real clock ([`live`]).

#![allow(dead_code)]

pub mod inject;
pub mod live;
pub mod process;
pub mod rng;
pub mod scenario;
pub mod setup;
pub mod stepped;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ehs_can::{MemoryBus, MemoryBusEnd};
use ehs_control::ControllerParams;
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_loop::core::{Core, CoreConfig, SharedTrajectory, Timing};
use ehs_loop::telemetry::CycleRecord;
use ehs_model::PlantParams;
use ehs_node::node::{JointNode, NodeOptions, STEP};
use ehs_protocol::{NodeState, ProtocolConfig, SensorFrame};
use ehs_safety::{LimitsParams, SafetyParams};
use ehs_trajectory::{Sine, Trajectory};

use inject::{Faults, Inject};

pub const PERIOD_S: f64 = 1e-3;
pub const PERIOD: Duration = Duration::from_millis(1);
/// The joint's angle at the start, at rest holding gravity, rad.
const START_RAD: f64 = 0.1;

/// The core and the joint node, one period per [`Rig::step`]. In each period the node's
/// step at the period's start sends its sensor frame before the core runs (so that the
/// core sees exactly the joint's dead time), and its next step, 100 us later, takes the
/// period's command. The public knobs below act from the next period on.
pub struct Rig {
    pub core: Core<Inject<MemoryBusEnd>>,
    /// The joint node's link (its end of the bus).
    pub node: JointNodeLink<MemoryBusEnd>,
    /// The simulated joint node.
    pub joint: JointNode,
    /// Control time (the core's).
    pub now: Duration,
    pub estop: Arc<AtomicBool>,
    /// The joint's frames are lost (it seems silent).
    pub silent: bool,
    /// Overrides the next sensor frame.
    pub next_sensor: Option<SensorFrame>,
    pub overruns: u32,
    /// The coil current the node applies, A.
    pub current_a: f64,
    /// What the joint's heartbeats report instead of the node's own state.
    pub joint_state: Option<NodeState>,
    /// The joint's heartbeats reach the core.
    pub heartbeats: bool,
    /// The next command is still on time when it is ready to be sent.
    pub on_time: bool,
    /// The controller end's bus state, as the CAN controller would report it.
    pub bus_state: ehs_can::StateHandle,
    pub records: Vec<CycleRecord>,
    /// The sensor reads the joint this far off its angle (pushed by an outside torque).
    angle_offset_rad: f64,
    /// Periods run.
    periods: u32,
    /// Time of the node's next step.
    next_step: Duration,
}

pub fn sine() -> SharedTrajectory {
    let s: Arc<dyn Trajectory> =
        Arc::new(Sine::new(10f64.to_radians(), 20f64.to_radians(), 1.0).expect("valid sine"));
    SharedTrajectory(s)
}

impl Rig {
    pub fn new(dead_time_s: f64) -> Self {
        Self::with(
            dead_time_s,
            SafetyParams::default(),
            LimitsParams::default(),
        )
    }

    pub fn with(dead_time_s: f64, safety: SafetyParams, limits: LimitsParams) -> Self {
        let params = PlantParams {
            dead_time_s,
            ..PlantParams::default()
        };
        let protocol = ProtocolConfig::new(params.rated_current);
        let (a, b) = MemoryBus::pair(256);
        let bus_state = a.state_handle();
        let link = ControllerLink::new(Inject::new(a, &protocol), &protocol).expect("protocol");
        let node = JointNodeLink::new(b, &protocol).expect("valid protocol");
        let options = NodeOptions::new(&protocol, START_RAD);
        let joint = JointNode::new(&params, &protocol, &options).expect("valid joint");
        let cfg = CoreConfig {
            period_s: PERIOD_S,
            plant: params,
            controller: ControllerParams::default(),
            limits: limits.si(),
            safety,
            blend_s: 0.5,
            mounting: ehs_model::Mounting::IDENTITY,
        };
        let estop = Arc::new(AtomicBool::new(false));
        let core = Core::new(link, cfg, sine(), 2, estop.clone());
        Self {
            core,
            node,
            joint,
            now: Duration::ZERO,
            estop,
            silent: false,
            next_sensor: None,
            overruns: 0,
            current_a: 0.0,
            joint_state: None,
            heartbeats: true,
            on_time: true,
            bus_state,
            records: Vec::new(),
            angle_offset_rad: 0.0,
            periods: 0,
            next_step: Duration::ZERO,
        }
    }

    /// One period: the node's step at its start (its sensor frame), the core, then the
    /// node's steps through the rest of it (the first takes the command).
    pub fn step(&mut self) -> CycleRecord {
        self.before_cycle();
        let elapsed = if self.on_time {
            Duration::ZERO
        } else {
            Duration::from_secs(1)
        };
        let timing = Timing {
            now: self.now,
            latency: Duration::ZERO,
            exec: Duration::ZERO,
            consecutive_overruns: self.overruns,
            overruns: u64::from(self.overruns),
        };
        let record = self.core.cycle_checked(timing, || elapsed);
        self.after_cycle();
        self.records.push(record);
        record
    }

    /// Before the core's period: the knobs into the injection layer, the node's steps
    /// up to the period's start.
    pub fn before_cycle(&mut self) {
        let faults = Faults {
            silent: self.silent,
            no_heartbeats: !self.heartbeats,
            joint_state: self.joint_state,
            next_sensor: self.next_sensor.take(),
            angle_offset_rad: self.angle_offset_rad,
        };
        self.core.link_mut().bus_mut().faults = faults;
        self.node_receive();
    }

    /// After the core's period: the time moves one period, the node steps through it.
    pub fn after_cycle(&mut self) {
        self.periods += 1;
        self.now = PERIOD * self.periods;
        let end = self.now;
        while self.next_step < end {
            self.joint.step(&mut self.node, self.next_step);
            self.next_step += STEP;
        }
        self.current_a = self.joint.current_a();
    }

    /// The node runs its steps up to now: it takes what the core sent since.
    pub fn node_receive(&mut self) {
        let now = self.now;
        while self.next_step <= now {
            self.joint.step(&mut self.node, self.next_step);
            self.next_step += STEP;
        }
        self.current_a = self.joint.current_a();
    }

    /// From now on the joint is `rad` off where it was, as the core sees it.
    pub fn push_joint(&mut self, rad: f64) {
        self.angle_offset_rad += rad;
    }

    pub fn run(&mut self, periods: usize) {
        for _ in 0..periods {
            self.step();
        }
    }

    /// Arms (100 valid frames) and starts.
    pub fn arm_and_start(&mut self) {
        self.core
            .command(ehs_loop::core::Command::Arm, self.now)
            .expect("arm");
        self.run(110);
        self.core
            .command(ehs_loop::core::Command::Start, self.now)
            .expect("start");
    }

    pub fn true_angle(&self) -> f64 {
        self.joint.plant_state().theta_rad
    }
}

/// Steps `rig` until a period's record is in `want`, at most `max` periods.
pub fn run_until_state(rig: &mut Rig, want: ehs_loop::telemetry::StateCode, max: usize) -> bool {
    (0..max).any(|_| rig.step().state == want)
}
