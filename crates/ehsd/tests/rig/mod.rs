//! A deterministic in-process rig: the control core and a simulated joint node on a
//! memory bus, stepped period by period (no real time), for the core's tests. Its
//! modules run the whole control loop: on simulated time on the test's thread
//! ([`stepped`]), or on a real thread paced by a real clock ([`live`]).

#![allow(dead_code)]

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
use ehs_model::{DeadTime, Plant, PlantParams, PlantState, chamber_pressures_pa};
use ehs_protocol::{FaultCode, NodeState, ProtocolConfig, SensorFrame, SensorStatus, ValveMode};
use ehs_safety::{LimitsParams, SafetyParams};
use ehs_trajectory::{Sine, Trajectory};

pub const PERIOD_S: f64 = 1e-3;
pub const PERIOD: Duration = Duration::from_millis(1);

pub struct Rig {
    pub core: Core<MemoryBusEnd>,
    pub node: JointNodeLink<MemoryBusEnd>,
    pub plant: Plant,
    pub delay: DeadTime<PlantState>,
    pub params: PlantParams,
    /// Control time (the core's).
    pub now: Duration,
    pub estop: Arc<AtomicBool>,
    /// The joint stops sending sensor frames.
    pub silent: bool,
    /// Overrides the next sensor frame.
    pub next_sensor: Option<SensorFrame>,
    pub overruns: u32,
    pub current_a: f64,
    /// What the joint's heartbeats report.
    pub joint_state: NodeState,
    /// The joint sends heartbeats.
    pub heartbeats: bool,
    /// The next command is still on time when it is ready to be sent.
    pub on_time: bool,
    /// The controller end's bus state, as the CAN controller would report it.
    pub bus_state: ehs_can::StateHandle,
    pub records: Vec<CycleRecord>,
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
        let link = ControllerLink::new(a, &protocol).expect("valid protocol");
        let node = JointNodeLink::new(b, &protocol).expect("valid protocol");
        let cfg = CoreConfig {
            period_s: PERIOD_S,
            plant: params.clone(),
            controller: ControllerParams::default(),
            limits: limits.si(),
            safety,
            blend_s: 0.5,
        };
        let estop = Arc::new(AtomicBool::new(false));
        let core = Core::new(link, cfg, sine(), 2, estop.clone());
        let mut plant = Plant::new(&params);
        let start = PlantState {
            theta_rad: 0.1,
            pl_pa: params.gravity_torque * 0.1f64.sin() / (params.piston_area_m2() * params.R),
            ..PlantState::default()
        };
        plant.set_state(start);
        // The node sends its frame in the same step, before the core runs: the core sees
        // exactly the dead time.
        let samples = ehs_model::samples_for(dead_time_s, PERIOD_S);
        Self {
            core,
            node,
            plant,
            delay: DeadTime::new(samples, start),
            params,
            now: Duration::ZERO,
            estop,
            silent: false,
            next_sensor: None,
            overruns: 0,
            current_a: 0.0,
            joint_state: NodeState::Running,
            heartbeats: true,
            on_time: true,
            bus_state,
            records: Vec::new(),
        }
    }

    /// One period: the node sends its (delayed) sensor frame, the core runs, the node
    /// applies the command it received, the plant integrates.
    pub fn step(&mut self) -> CycleRecord {
        let seen = self.delay.push(self.plant.state());
        if !self.silent {
            let (p1, p2) = chamber_pressures_pa(seen.pl_pa, self.params.Ps, self.params.eta);
            let frame = self.next_sensor.take().unwrap_or(SensorFrame {
                status: SensorStatus::default(),
                angle_rad: Some(seen.theta_rad),
                p1_pa: Some(p1.max(0.0)),
                p2_pa: Some(p2.max(0.0)),
            });
            self.node.send_sensor(&frame).expect("sensor frame fits");
            if self.heartbeats && (self.now.as_nanos() / PERIOD.as_nanos()).is_multiple_of(20) {
                let _ = self.node.send_heartbeat(self.joint_state, FaultCode::NONE);
            }
        }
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
        self.node_receive();
        self.plant.advance(self.current_a, 0.0, PERIOD_S);
        self.now += PERIOD;
        self.records.push(record);
        record
    }

    /// The node takes the newest command: active commands drive the valve, anything
    /// else de-energises it.
    pub fn node_receive(&mut self) {
        self.node.poll(self.now);
        if let Some(cmd) = self.node.latest_command() {
            self.current_a = if cmd.value.mode == ValveMode::Active {
                cmd.value.current_a
            } else {
                0.0
            };
        }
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
        self.plant.state().theta_rad
    }
}

/// Steps `rig` until a period's record is in `want`, at most `max` periods.
pub fn run_until_state(rig: &mut Rig, want: ehs_loop::telemetry::StateCode, max: usize) -> bool {
    (0..max).any(|_| rig.step().state == want)
}
