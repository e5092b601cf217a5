//! The control core's period for 1, 2 and 4 joints (`Joints::cycle_checked`: every joint's
//! drain, checks, SMC-SP law, the one stop, the commands sent), each joint running the
//! gait against a node on its own memory bus that echoes the commanded joint as a
//! perfect one. A measuring command, not criterion: it prints each count's execution
//! time per period (p50, p99, max over `PERIODS` periods, CLOCK_MONOTONIC) and the
//! ratio of the p99s to one joint's, run in the same minute:
//! `cargo bench -p ehs-loop --bench joints`.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use ehs_can::{MemoryBus, MemoryBusEnd};
use ehs_control::ControllerParams;
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_loop::core::{Command, Core, CoreConfig, SharedTrajectory, Timing};
use ehs_loop::joints::Joints;
use ehs_model::{Mounting, PlantParams};
use ehs_protocol::{FaultCode, NodeState, ProtocolConfig, SensorFrame};
use ehs_safety::{LimitsParams, SafetyParams};
use ehs_trajectory::{Trajectory, TrajectorySpec};

/// Periods measured per joint count.
const PERIODS: usize = 20_000;
const PERIOD: Duration = Duration::from_millis(1);

struct Rig {
    joints: Joints<MemoryBusEnd>,
    nodes: Vec<JointNodeLink<MemoryBusEnd>>,
    angles: Vec<f64>,
    now: Duration,
}

impl Rig {
    fn new(n: u8) -> Self {
        let plant = PlantParams::default();
        let reference = ehs_trajectory::ReferenceParams::default();
        let estop = Arc::new(AtomicBool::new(false));
        let (mut cores, mut nodes) = (Vec::new(), Vec::new());
        for id in 1..=n {
            let protocol = ProtocolConfig::new(plant.rated_current)
                .for_node(id)
                .expect("node id");
            let (a, b) = MemoryBus::pair(64);
            let gait: Arc<dyn Trajectory> =
                Arc::from(TrajectorySpec::Gait.build(&reference).expect("gait"));
            let cfg = CoreConfig {
                period_s: PERIOD.as_secs_f64(),
                plant: plant.clone(),
                controller: ControllerParams::default(),
                limits: LimitsParams::default().si(),
                safety: SafetyParams::default(),
                blend_s: 1.0,
                mounting: Mounting::IDENTITY,
            };
            let link = ControllerLink::new(a, &protocol).expect("protocol");
            cores.push(Core::new(
                link,
                cfg,
                SharedTrajectory(gait),
                u32::MAX,
                estop.clone(),
            ));
            nodes.push(JointNodeLink::new(b, &protocol).expect("protocol"));
        }
        let mut rig = Self {
            joints: Joints::new(cores).expect("1 to 4 joints"),
            angles: vec![0.0; nodes.len()],
            nodes,
            now: Duration::ZERO,
        };
        rig.joints.command(Command::Arm, rig.now).expect("arm");
        for _ in 0..200 {
            rig.period();
        }
        rig.joints.command(Command::Start, rig.now).expect("start");
        rig.period();
        let running = rig
            .joints
            .cores()
            .iter()
            .all(|c| c.state() == ehs_safety::State::Running);
        assert!(running, "every joint runs the gait");
        rig
    }

    /// One period: the nodes' frames, the joints' period (timed), the nodes read
    /// theirs. Returns the joints' period's execution time.
    fn period(&mut self) -> Duration {
        for (node, angle) in self.nodes.iter_mut().zip(&self.angles) {
            let frame = SensorFrame {
                status: Default::default(),
                angle_rad: Some(*angle),
                p1_pa: None,
                p2_pa: None,
            };
            node.send_sensor(&frame).expect("fits");
            if self.now.as_millis() % 20 == 0 {
                node.send_heartbeat(NodeState::Running, FaultCode::NONE)
                    .expect("fits");
            }
        }
        let timing = Timing {
            now: self.now,
            ..Timing::default()
        };
        let angles = &mut self.angles;
        let started = Instant::now();
        self.joints.cycle_checked(
            &timing,
            || Duration::ZERO,
            || 0,
            |r| {
                // A perfect joint: at the reference it was given.
                if r.ref_rad.is_finite() {
                    angles[usize::from(r.joint)] = r.ref_rad;
                }
            },
        );
        let took = started.elapsed();
        for node in &mut self.nodes {
            node.poll(self.now);
        }
        self.now += PERIOD;
        took
    }
}

/// p50, p99 and max of `samples`, µs.
fn percentiles(mut samples: Vec<Duration>) -> (f64, f64, f64) {
    samples.sort();
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q) as usize].as_secs_f64() * 1e6;
    (at(0.5), at(0.99), at(1.0))
}

fn main() {
    // `cargo test --benches` runs this with `--bench` absent: measure less then.
    let quick = !std::env::args().any(|a| a == "--bench");
    let periods = if quick { 500 } else { PERIODS };
    let mut one_p99 = None;
    for n in [1u8, 2, 4] {
        let mut rig = Rig::new(n);
        let samples: Vec<Duration> = (0..periods).map(|_| rig.period()).collect();
        let (p50, p99, max) = percentiles(samples);
        let base = *one_p99.get_or_insert(p99);
        println!(
            "joints {n}: period exec p50 {p50:.2} us  p99 {p99:.2} us  max {max:.2} us  \
             p99 {:.2}x one joint's",
            p99 / base
        );
    }
}
