//! One stop for every joint, on simulated time: each joint's core against its own node on
//! its own memory bus, the nodes echoing a perfect joint at the trajectory's angle. For
//! every joint and every fault source the memory bus can script, a fault on joint k
//! stops every joint in the same period, in the stricter of category 1 and joint k's
//! category; operator commands act on all joints or none.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ehs_can::{BusState, MemoryBus, MemoryBusEnd, StateHandle};
use ehs_control::ControllerParams;
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_model::{Mounting, PlantParams};
use ehs_protocol::{EStopCause, FaultCode, NodeState, ProtocolConfig, SensorFrame};
use ehs_safety::{FaultKind, LimitsParams, SafetyParams, StopCategory};
use ehs_trajectory::{Sine, Trajectory};

use super::{Joints, MAX_JOINTS};
use crate::core::{Command, Core, CoreConfig, CoreRefusal, SharedTrajectory, Timing};
use crate::telemetry::{CycleRecord, StateCode};

const PERIOD: Duration = Duration::from_millis(1);
/// The joints' (constant) angle, rad: inside the soft band.
const ANGLE_RAD: f64 = 0.1;

/// One joint's simulated node: what it sends each period.
struct Node {
    link: JointNodeLink<MemoryBusEnd>,
    /// The state of the controller's end of the joint's bus.
    bus: StateHandle,
    angle_rad: f64,
    silent: bool,
    state: NodeState,
}

struct Bench {
    joints: Joints<MemoryBusEnd>,
    nodes: Vec<Node>,
    estop: Arc<AtomicBool>,
    now: Duration,
}

impl Bench {
    /// `n` joints on their nodes (the second mirrored, to show the mounting changes
    /// nothing here), running.
    fn running(n: usize) -> Self {
        let plant = PlantParams::default();
        let estop = Arc::new(AtomicBool::new(false));
        let (mut cores, mut nodes) = (Vec::new(), Vec::new());
        for i in 0..n {
            let node_id = u8::try_from(i + 1).expect("small");
            let protocol = ProtocolConfig::new(plant.rated_current)
                .for_node(node_id)
                .expect("node ids 1 to 4");
            let (a, b) = MemoryBus::pair(64);
            // The controller's end: the state its core reads.
            let bus = a.state_handle();
            let mounting = Mounting {
                angle_sign: if i == 1 { -1.0 } else { 1.0 },
                angle_offset_rad: 0.0,
            };
            let cfg = CoreConfig {
                period_s: PERIOD.as_secs_f64(),
                plant: plant.clone(),
                controller: ControllerParams::default(),
                limits: LimitsParams::default().si(),
                safety: SafetyParams::default(),
                blend_s: 0.05,
                mounting,
            };
            let hold: Arc<dyn Trajectory> =
                Arc::new(Sine::new(ANGLE_RAD, 0.0, 1.0).expect("valid sine"));
            let link = ControllerLink::new(a, &protocol).expect("valid protocol");
            cores.push(Core::new(
                link,
                cfg,
                SharedTrajectory(hold),
                2,
                estop.clone(),
            ));
            nodes.push(Node {
                bus,
                link: JointNodeLink::new(b, &protocol).expect("valid protocol"),
                angle_rad: mounting.raw_angle(ANGLE_RAD),
                silent: false,
                state: NodeState::Running,
            });
        }
        let mut bench = Self {
            joints: Joints::new(cores).expect("1 to 4 joints"),
            nodes,
            estop,
            now: Duration::ZERO,
        };
        bench.step();
        bench.joints.command(Command::Arm, bench.now).expect("arm");
        bench.until("armed", |r| r.iter().all(|r| r.state == StateCode::Armed));
        bench
            .joints
            .command(Command::Start, bench.now)
            .expect("start");
        for _ in 0..200 {
            let records = bench.step();
            assert!(
                records.iter().all(|r| r.state == StateCode::Running),
                "{records:?}"
            );
        }
        bench
    }

    /// One period: every node's frames, the joints' period, the nodes read theirs.
    fn step(&mut self) -> Vec<CycleRecord> {
        let beat = self.now.as_millis() % 20 == 0;
        for node in &mut self.nodes {
            if node.silent {
                continue;
            }
            let frame = SensorFrame {
                status: Default::default(),
                angle_rad: Some(node.angle_rad),
                p1_pa: None,
                p2_pa: None,
            };
            node.link.send_sensor(&frame).expect("fits");
            if beat {
                node.link
                    .send_heartbeat(node.state, FaultCode::NONE)
                    .expect("fits");
            }
        }
        let mut records = Vec::new();
        let timing = Timing {
            now: self.now,
            ..Timing::default()
        };
        let skew = self
            .joints
            .cycle_checked(&timing, || Duration::ZERO, || 0, |r| records.push(r));
        assert_eq!(skew, 0, "the test's wall clock stands still");
        for node in &mut self.nodes {
            node.link.poll(self.now);
        }
        self.now += PERIOD;
        records
    }

    /// Runs periods until `done` holds for a period's records (at most 2 s).
    fn until(&mut self, what: &str, done: impl Fn(&[CycleRecord]) -> bool) -> Vec<CycleRecord> {
        for _ in 0..2000 {
            let records = self.step();
            if done(&records) {
                return records;
            }
        }
        panic!("not {what} within 2 s: {:?}", self.step());
    }

    /// The current each node's valve last got, A (raw: the node's coordinates).
    fn valve_currents(&self) -> Vec<f64> {
        self.nodes
            .iter()
            .map(|n| n.link.latest_command().map_or(0.0, |c| c.value.current_a))
            .collect()
    }
}

/// A fault source the memory bus can script on one joint, and the stop it is.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// The joint's sensor falls silent (E101, category 0).
    SensorTimeout,
    /// Its angle jumps (E102, category 0).
    Implausible,
    /// Its bus goes error-passive (category 0).
    BusErrorPassive,
    /// Its node reports a fault in its heartbeat (category 0).
    NodeFault,
    /// Its node sends an engaged e-stop frame (category 0).
    EStopFrame,
    /// Its angle moves faster than the velocity limit (category 1).
    VelocityLimit,
}

impl Source {
    const ALL: [Self; 6] = [
        Self::SensorTimeout,
        Self::Implausible,
        Self::BusErrorPassive,
        Self::NodeFault,
        Self::EStopFrame,
        Self::VelocityLimit,
    ];

    fn inject(self, node: &mut Node) {
        match self {
            Self::SensorTimeout => node.silent = true,
            Self::Implausible => node.angle_rad += 0.5,
            Self::BusErrorPassive => node.bus.set(BusState::ErrorPassive),
            Self::NodeFault => {
                node.state = NodeState::Fault;
                node.link
                    .send_heartbeat(NodeState::Fault, FaultCode::JOINT_VALVE_OUTPUT)
                    .expect("fits");
            }
            Self::EStopFrame => node
                .link
                .send_estop(EStopCause::ButtonPressed, true)
                .expect("fits"),
            // 0.6 deg a period: 10 rad/s, twice the limit, inside the jump bound.
            Self::VelocityLimit => node.angle_rad += 0.6f64.to_radians(),
        }
    }

    /// Keeps the fault going (a moving angle keeps moving).
    fn keep(self, node: &mut Node) {
        if let Self::VelocityLimit = self {
            node.angle_rad += 0.6f64.to_radians();
        }
    }
}

#[test]
fn a_fault_on_any_joint_stops_every_joint_in_the_same_period() {
    for n in [2, MAX_JOINTS] {
        for k in 0..n {
            for source in Source::ALL {
                let mut bench = Bench::running(n);
                source.inject(&mut bench.nodes[k]);
                let mut period = 0;
                let records = loop {
                    let records = bench.step();
                    if records[k].state != StateCode::Running {
                        break records;
                    }
                    period += 1;
                    assert!(period < 100, "{source:?} on joint {k} of {n}: no fault");
                    source.keep(&mut bench.nodes[k]);
                };
                let cause = bench.joints.cores()[k].stop_cause().expect("a fault");
                let category = cause.kind.category();
                let what = format!("{source:?} ({cause}) on joint {k} of {n}");
                assert!(!cause.kind.is_other_joint(), "{what}");
                for (j, record) in records.iter().enumerate() {
                    assert_ne!(
                        record.state,
                        StateCode::Running,
                        "{what}: joint {j} runs on"
                    );
                    assert_eq!(usize::from(record.joint), j);
                    if j == k {
                        continue;
                    }
                    let other = bench.joints.cores()[j].stop_cause().expect("stopped");
                    // An e-stop frame e-stops every joint itself.
                    if other.kind == FaultKind::EStopBus {
                        continue;
                    }
                    let want = FaultKind::other_joint(category);
                    assert_eq!(other.kind, want, "{what}: joint {j}");
                    assert_eq!(other.value, k as f64, "{what}: the faulted joint's index");
                    let state = if category == StopCategory::Cat0 {
                        StateCode::Faulted
                    } else {
                        StateCode::Stopping
                    };
                    assert_eq!(record.state, state, "{what}: joint {j}");
                }
                // Every valve reaches zero within the ramp, and stays there.
                for _ in 0..300 {
                    bench.step();
                }
                assert_eq!(bench.valve_currents(), vec![0.0; n], "{what}");
                assert!(
                    bench.joints.cores().iter().all(|c| c.latched()),
                    "{what}: every joint latched"
                );
            }
        }
    }
}

#[test]
fn an_operator_estop_stops_every_joint_in_the_period_or_at_mid_period() {
    let mut bench = Bench::running(3);
    bench.estop.store(true, Ordering::Release);
    let records = bench.step();
    assert!(
        records.iter().all(|r| r.state == StateCode::EStopped),
        "{records:?}"
    );

    let mut bench = Bench::running(3);
    bench.estop.store(true, Ordering::Release);
    assert!(bench.joints.estop_check(bench.now));
    assert!(bench.joints.cores().iter().all(|c| c.latched()));
    for node in &mut bench.nodes {
        node.link.poll(bench.now);
    }
    assert_eq!(
        bench.valve_currents(),
        vec![0.0; 3],
        "zero at once, every valve"
    );
}

#[test]
fn commands_act_on_every_joint_or_on_none() {
    let mut bench = Bench::running(2);
    bench.nodes[1].silent = true;
    bench.until("faulted", |r| r[1].state != StateCode::Running);
    for _ in 0..300 {
        bench.step();
    }
    // Its frames and heartbeats back.
    bench.nodes[1].silent = false;
    for _ in 0..40 {
        bench.step();
    }
    // Both latched: a start is refused whole, a reset clears both.
    assert!(bench.joints.command(Command::Start, bench.now).is_err());
    bench
        .joints
        .command(Command::Reset, bench.now)
        .expect("reset");
    let records = bench.step();
    assert!(
        records.iter().all(|r| r.state == StateCode::Disabled),
        "{records:?}"
    );
    // One joint refusing (its angle outside the soft band) refuses the start for both.
    bench.joints.command(Command::Arm, bench.now).expect("arm");
    bench.until("armed", |r| r.iter().all(|r| r.state == StateCode::Armed));
    // Joint 0 moves (within the jump bound) to 50 deg, past its soft band.
    while bench.nodes[0].angle_rad < 50f64.to_radians() {
        bench.nodes[0].angle_rad += 1f64.to_radians();
        bench.step();
    }
    bench.step();
    let refused = bench.joints.command(Command::Start, bench.now);
    assert!(
        matches!(
            refused,
            Err(CoreRefusal::NotAtAValidPosition) | Err(CoreRefusal::Safety(_))
        ),
        "{refused:?}"
    );
    let records = bench.step();
    assert!(
        records.iter().all(|r| r.state != StateCode::Running),
        "no joint started: {records:?}"
    );
}
