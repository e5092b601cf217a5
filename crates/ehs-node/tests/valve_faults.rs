//! A reversed and a stuck valve injected into the simulated joint: the plant does what
//! such a valve would do, whatever is commanded.

use std::time::Duration;

use ehs_can::{MemoryBus, MemoryBusEnd};
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_model::PlantParams;
use ehs_node::node::{JointNode, NodeOptions};
use ehs_node::valve_fault::{ValveFaultStatus, ValveFaults};
use ehs_protocol::{NodeState, ProtocolConfig, ValveMode};

/// Node steps per 1 kHz command period.
const STEPS_PER_MS: u32 = 10;

struct Rig {
    node: JointNode,
    link: JointNodeLink<MemoryBusEnd>,
    controller: ControllerLink<MemoryBusEnd>,
    steps: u32,
}

impl Rig {
    /// A joint without gravity at 0 rad, so that only the valve moves it.
    fn new(valve_faults: ValveFaults, valve_lag: bool) -> Self {
        let plant = PlantParams {
            gravity_torque: 0.0,
            valve_lag,
            ..PlantParams::default()
        };
        let cfg = ProtocolConfig::new(plant.rated_current);
        let options = NodeOptions {
            valve_faults,
            ..NodeOptions::new(&cfg, 0.0)
        };
        let node = JointNode::new(&plant, &cfg, &options).expect("valid node");
        let (a, b) = MemoryBus::pair(4096);
        Self {
            node,
            link: JointNodeLink::new(b, &cfg).expect("valid"),
            controller: ControllerLink::new(a, &cfg).expect("valid"),
            steps: 0,
        }
    }

    /// Active commands of `current_a` at 1 kHz for `ms` milliseconds, or silence when
    /// `current_a` is `None` (the deadman trips).
    fn run(&mut self, current_a: Option<f64>, ms: u32) {
        for _ in 0..ms {
            if let Some(current_a) = current_a {
                self.controller
                    .send_command(current_a, ValveMode::Active, NodeState::Running)
                    .expect("room");
            }
            for _ in 0..STEPS_PER_MS {
                let now = self.node.step_period() * self.steps;
                self.node.step(&mut self.link, now);
                self.steps += 1;
            }
            while let Ok(Some(_)) = ehs_can::CanBus::try_recv(self.controller.bus_mut()) {}
        }
    }

    fn theta_rad(&self) -> f64 {
        self.node.plant_state().theta_rad
    }

    fn omega_rad_s(&self) -> f64 {
        self.node.plant_state().omega_rad_s
    }
}

fn after_ms(ms: u64) -> Option<Duration> {
    Some(Duration::from_millis(ms))
}

#[test]
fn without_faults_a_positive_current_drives_the_joint_positive() {
    let mut rig = Rig::new(ValveFaults::default(), false);
    rig.run(Some(0.002), 100);
    assert!(rig.omega_rad_s() > 0.5, "{}", rig.omega_rad_s());
    assert_eq!(rig.node.valve_current_a(), rig.node.current_a());
    assert_eq!(rig.node.valve_fault_status(), ValveFaultStatus::default());
}

#[test]
fn a_reversed_valve_drives_the_joint_against_a_positive_current() {
    let mut rig = Rig::new(
        ValveFaults {
            reversed_after: after_ms(0),
            ..ValveFaults::default()
        },
        false,
    );
    rig.run(Some(0.002), 100);
    assert!(rig.omega_rad_s() < -0.5, "{}", rig.omega_rad_s());
    assert!(rig.theta_rad() < -0.02, "{}", rig.theta_rad());
    // The command as the protocol quantised it is on the coil; the flow is reversed.
    assert!((rig.node.current_a() - 0.002).abs() < 1e-6);
    assert_eq!(rig.node.valve_current_a(), -rig.node.current_a());
    assert!(rig.node.valve_fault_status().reversed);
}

#[test]
fn a_valve_reversed_at_its_onset_turns_the_motion_round() {
    let mut rig = Rig::new(
        ValveFaults {
            reversed_after: after_ms(100),
            ..ValveFaults::default()
        },
        false,
    );
    rig.run(Some(0.002), 99);
    assert!(rig.omega_rad_s() > 0.5, "{}", rig.omega_rad_s());
    assert!(!rig.node.valve_fault_status().reversed);
    let theta_at_onset = rig.theta_rad();
    rig.run(Some(0.002), 200);
    assert!(rig.omega_rad_s() < -0.5, "{}", rig.omega_rad_s());
    assert!(rig.theta_rad() < theta_at_onset);
}

#[test]
fn a_stuck_valve_keeps_the_joint_moving_when_the_command_goes_to_zero() {
    let stuck = ValveFaults {
        stuck_after: after_ms(100),
        ..ValveFaults::default()
    };
    let (mut healthy, mut faulty) = (
        Rig::new(ValveFaults::default(), false),
        Rig::new(stuck, false),
    );
    for rig in [&mut healthy, &mut faulty] {
        rig.run(Some(0.002), 100);
        rig.run(Some(0.0), 200);
    }
    // The healthy valve closes and the joint stops (hydraulically locked; what is left
    // is the decaying 18 Hz oil-spring oscillation).
    assert!(
        healthy.omega_rad_s().abs() < 0.2,
        "{}",
        healthy.omega_rad_s()
    );
    // The stuck one still flows at its frozen opening: the joint keeps going.
    assert!(faulty.omega_rad_s() > 0.5, "{}", faulty.omega_rad_s());
    assert!(faulty.theta_rad() > healthy.theta_rad() + 0.1);
    let kv = PlantParams::default().Kv;
    let status = faulty.node.valve_fault_status();
    let opening_m = status.stuck_opening_m.expect("stuck");
    assert!((opening_m - kv * 0.002).abs() < 1e-6 * kv, "{opening_m}");
    assert!((faulty.node.valve_current_a() - opening_m / kv).abs() < 1e-15);
    assert_eq!(faulty.node.current_a(), 0.0, "the command went to zero");
}

#[test]
fn a_stuck_valve_ignores_the_deadman_and_reverse_commands() {
    let mut rig = Rig::new(
        ValveFaults {
            stuck_after: after_ms(50),
            ..ValveFaults::default()
        },
        false,
    );
    rig.run(Some(0.002), 60);
    rig.run(Some(-0.004), 50);
    assert!(rig.omega_rad_s() > 0.5, "{}", rig.omega_rad_s());
    let theta = rig.theta_rad();
    rig.run(None, 50);
    assert!(rig.node.deadman_latched());
    assert_eq!(rig.node.current_a(), 0.0);
    assert!(
        rig.theta_rad() > theta + 0.02,
        "still moving after the deadman"
    );
}

#[test]
fn with_the_valve_lag_the_stuck_spool_holds_its_opening() {
    let mut rig = Rig::new(
        ValveFaults {
            stuck_after: after_ms(30),
            ..ValveFaults::default()
        },
        true,
    );
    rig.run(Some(0.003), 30);
    let opening_m = rig.node.plant_state().xv_m;
    assert!(opening_m > 0.0);
    rig.run(Some(0.0), 100);
    let held_m = rig.node.plant_state().xv_m;
    assert!(
        (held_m - opening_m).abs() < 1e-9 * opening_m,
        "{held_m} vs {opening_m}"
    );
    assert!(rig.omega_rad_s() > 0.5, "{}", rig.omega_rad_s());
}
