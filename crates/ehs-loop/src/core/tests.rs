//! The core's time and fault order against a joint node on a memory bus: ages are
//! compared with the protocol's timeouts exactly, our heartbeat keeps its period
//! exactly, and the first fault of a period in the checks' order is the one latched.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ehs_can::{BusState, MemoryBus, MemoryBusEnd, StateHandle};
use ehs_control::ControllerParams;
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_model::PlantParams;
use ehs_protocol::{FaultCode, NodeState, ProtocolConfig, SensorFrame};
use ehs_safety::{FaultKind, LimitsParams, SafetyParams, State};
use ehs_trajectory::{Sine, Trajectory};

use super::{Command, Core, CoreConfig, SharedTrajectory, Timing};
use crate::telemetry::CycleRecord;

const PERIOD: Duration = Duration::from_millis(1);

struct Bench {
    core: Core<MemoryBusEnd>,
    node: JointNodeLink<MemoryBusEnd>,
    bus: StateHandle,
    now: Duration,
    /// The periods (their start) whose frames brought the node our heartbeat.
    heartbeats: Vec<Duration>,
}

impl Bench {
    fn new() -> Self {
        let plant = PlantParams::default();
        let protocol = ProtocolConfig::new(plant.rated_current);
        let (a, b) = MemoryBus::pair(64);
        let bus = a.state_handle();
        let cfg = CoreConfig {
            period_s: PERIOD.as_secs_f64(),
            plant,
            controller: ControllerParams::default(),
            limits: LimitsParams::default().si(),
            safety: SafetyParams::default(),
            blend_s: 0.5,
            mounting: ehs_model::Mounting::IDENTITY,
        };
        let sine: Arc<dyn Trajectory> = Arc::new(Sine::new(0.0, 0.1, 1.0).expect("valid sine"));
        let link = ControllerLink::new(a, &protocol).expect("valid protocol");
        let core = Core::new(
            link,
            cfg,
            SharedTrajectory(sine),
            2,
            Arc::new(AtomicBool::new(false)),
        );
        let node = JointNodeLink::new(b, &protocol).expect("valid protocol");
        Self {
            core,
            node,
            bus,
            now: Duration::ZERO,
            heartbeats: Vec::new(),
        }
    }

    /// One period: the node's frame with `angle_rad` (none: silent), the core, the node
    /// takes what the core sent.
    fn step(&mut self, angle_rad: Option<f64>) -> CycleRecord {
        if let Some(angle) = angle_rad {
            let frame = SensorFrame {
                status: Default::default(),
                angle_rad: Some(angle),
                p1_pa: None,
                p2_pa: None,
            };
            self.node.send_sensor(&frame).expect("fits");
        }
        let record = self.core.cycle(Timing {
            now: self.now,
            ..Timing::default()
        });
        if self.node.poll(self.now).controller_heartbeat.is_some() {
            self.heartbeats.push(self.now);
        }
        self.now += PERIOD;
        record
    }

    /// Arms and feeds `periods` frames: the core is active (arming or armed), so that a
    /// fault latches.
    fn arming(periods: usize) -> Self {
        let mut bench = Self::new();
        bench.core.command(Command::Arm, bench.now).expect("arm");
        for _ in 0..periods {
            bench.step(Some(0.1));
        }
        bench
    }

    fn latched(&self) -> Option<FaultKind> {
        self.core.state().latched().map(|f| f.kind)
    }
}

#[test]
fn the_heartbeat_goes_out_exactly_at_its_period() {
    let mut bench = Bench::new();
    for _ in 0..=200 {
        bench.step(Some(0.1));
    }
    // 20 ms (the default heartbeat period), never a period late.
    let every_20_ms: Vec<_> = (0..=200).step_by(20).map(Duration::from_millis).collect();
    assert_eq!(bench.heartbeats, every_20_ms);
}

#[test]
fn a_sensor_frame_is_too_old_only_beyond_the_timeout() {
    let mut bench = Bench::arming(10);
    // The timeout is 3 ms: three silent periods reach it, the fourth passes it.
    for _ in 0..3 {
        let record = bench.step(None);
        assert_eq!(bench.latched(), None, "age {} s", record.sensor_age_s);
    }
    let record = bench.step(None);
    assert_eq!(bench.latched(), Some(FaultKind::SensorTimeout));
    assert_eq!(record.sensor_age_s, 0.004);
    assert_eq!(record.fault_value, 0.004);
}

#[test]
fn a_joint_heartbeat_is_lost_only_beyond_its_timeout() {
    let mut bench = Bench::arming(1);
    bench
        .node
        .send_heartbeat(NodeState::Running, FaultCode::NONE)
        .expect("fits");
    let heard_at = bench.now;
    // The timeout is 100 ms: lost at the first period whose start is past it.
    while bench.now <= heard_at + Duration::from_millis(100) {
        bench.step(Some(0.1));
        assert_eq!(bench.latched(), None, "at {:?}", bench.now);
    }
    let record = bench.step(Some(0.1));
    assert_eq!(bench.latched(), Some(FaultKind::JointHeartbeatLost));
    assert_eq!(record.fault_value, 0.101);
}

#[test]
fn the_first_fault_in_the_checks_order_is_latched() {
    // Error-passive (a fault by default) alone.
    let mut bench = Bench::arming(10);
    bench.bus.set(BusState::ErrorPassive);
    bench.step(Some(0.1));
    assert!(
        matches!(bench.core.state(), State::Faulted(f) if f.kind == FaultKind::BusErrorPassive)
    );

    // With a timeout in the same period: the sensor's age is checked first.
    let mut bench = Bench::arming(10);
    for _ in 0..3 {
        bench.step(None);
    }
    bench.bus.set(BusState::ErrorPassive);
    bench.step(None);
    assert_eq!(bench.latched(), Some(FaultKind::SensorTimeout));

    // With an implausible frame (a jump of 0.5 rad, the bound is 2 deg): the frame's
    // check comes first.
    let mut bench = Bench::arming(10);
    bench.bus.set(BusState::ErrorPassive);
    bench.step(Some(0.6));
    assert_eq!(bench.latched(), Some(FaultKind::SensorImplausible));
}
