//! The node watches the controller's heartbeat: stepped in simulated time, a
//! lost heartbeat de-energises the valve, latches and is announced like the
//! deadman.

use std::time::Duration;

use ehs_can::{CanBus, MemoryBus, MemoryBusEnd};
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_model::PlantParams;
use ehs_node::node::{JointNode, NodeOptions};
use ehs_protocol::{FaultCode, Message, NodeState, ProtocolConfig, ValveMode, decode};

const MS: Duration = Duration::from_millis(1);

/// The node, its link and a controller link driven by hand, 100 us steps.
struct Rig {
    node: JointNode,
    link: JointNodeLink<MemoryBusEnd>,
    controller: ControllerLink<MemoryBusEnd>,
    cfg: ProtocolConfig,
    now: Duration,
}

impl Rig {
    fn new() -> Self {
        let plant = PlantParams::default();
        let cfg = ProtocolConfig::new(plant.rated_current);
        let node = JointNode::new(&plant, &cfg, &NodeOptions::new(&cfg, 0.1)).expect("valid");
        let (a, b) = MemoryBus::pair(4096);
        Self {
            node,
            link: JointNodeLink::new(b, &cfg).expect("valid"),
            controller: ControllerLink::new(a, &cfg).expect("valid"),
            cfg,
            now: Duration::ZERO,
        }
    }

    /// One millisecond of a controller: a command every 1 ms and, if
    /// `heartbeat`, its heartbeat every 20 ms; the node's ten steps.
    fn ms(&mut self, mode: ValveMode, current_a: f64, heartbeat: bool) {
        let supervisor = match mode {
            ValveMode::Active => NodeState::Running,
            _ => NodeState::Disarmed,
        };
        self.controller
            .send_command(current_a, mode, supervisor)
            .expect("room");
        if heartbeat && self.now.as_millis() % 20 == 0 {
            self.heartbeat();
        }
        for _ in 0..10 {
            self.node.step(&mut self.link, self.now);
            self.now += self.node.step_period();
        }
    }

    /// One controller heartbeat, now.
    fn heartbeat(&mut self) {
        self.controller
            .send_heartbeat(NodeState::Disarmed, FaultCode::NONE)
            .expect("room");
    }

    /// The emergencies the node sent since the last call, with their data.
    fn emergencies(&mut self) -> Vec<(FaultCode, [u8; 4])> {
        let mut out = Vec::new();
        while let Ok(Some(frame)) = self.controller.bus_mut().try_recv() {
            if let Ok((Message::Emergency(e), _)) = decode(&frame, &self.cfg) {
                out.push((e.fault, e.data));
            }
        }
        out
    }
}

#[test]
fn a_lost_controller_heartbeat_de_energises_latches_and_is_announced() {
    let mut rig = Rig::new();
    for _ in 0..200 {
        rig.ms(ValveMode::Active, 0.002, true);
    }
    assert!(!rig.node.heartbeat_lost());
    assert!((rig.node.current_a() - 0.002).abs() < 1e-6);
    rig.emergencies();
    // The last heartbeat went out at 180 ms. Commands keep coming, so only
    // the heartbeat watch can notice.
    let mut tripped_at = None;
    for _ in 0..150 {
        rig.ms(ValveMode::Active, 0.002, false);
        if rig.node.heartbeat_lost() && tripped_at.is_none() {
            tripped_at = Some(rig.now);
        }
    }
    let tripped_at = tripped_at.expect("the heartbeat loss latched");
    // Latched in the step at 280 ms, 100 ms after the heartbeat was polled;
    // `now` is after that millisecond's steps.
    assert_eq!(tripped_at, 281 * MS);
    assert_eq!(rig.node.current_a(), 0.0, "valve de-energised");
    assert_eq!(rig.node.node_state(), NodeState::Fault);
    assert_eq!(rig.node.fault(), FaultCode::JOINT_HEARTBEAT_LOST);
    assert!(!rig.node.deadman_latched(), "commands kept coming");
    assert_eq!(rig.node.stats().heartbeat_losses, 1);
    let emergencies = rig.emergencies();
    assert_eq!(
        emergencies,
        [(FaultCode::JOINT_HEARTBEAT_LOST, [100, 0, 0, 0])],
        "one emergency, 100 ms since the heartbeat"
    );
}

#[test]
fn the_watch_is_armed_by_the_first_heartbeat_only() {
    let mut rig = Rig::new();
    for _ in 0..500 {
        rig.ms(ValveMode::Active, 0.001, false);
    }
    assert!(!rig.node.heartbeat_lost(), "no heartbeat yet: not armed");
    assert!((rig.node.current_a() - 0.001).abs() < 1e-6);
}

#[test]
fn active_commands_stay_ignored_until_a_reset_with_the_heartbeat_back() {
    let mut rig = Rig::new();
    rig.ms(ValveMode::Disabled, 0.0, true);
    for _ in 0..120 {
        rig.ms(ValveMode::Active, 0.002, false);
    }
    assert!(rig.node.heartbeat_lost());
    rig.ms(ValveMode::Active, 0.002, false);
    assert_eq!(rig.node.current_a(), 0.0, "latched: active ignored");
    // A reset while the heartbeat is still missing clears nothing.
    rig.ms(ValveMode::FaultReset, 0.0, false);
    assert!(rig.node.heartbeat_lost());
    assert_eq!(rig.node.fault(), FaultCode::JOINT_HEARTBEAT_LOST);
    rig.emergencies();
    // The heartbeat is back: a reset clears the latch, the valve stays off.
    rig.heartbeat();
    rig.ms(ValveMode::FaultReset, 0.0, false);
    assert!(!rig.node.heartbeat_lost());
    assert_eq!(rig.node.fault(), FaultCode::NONE);
    assert_eq!(rig.node.current_a(), 0.0);
    assert_eq!(rig.emergencies(), [(FaultCode::NONE, [0; 4])]);
    rig.ms(ValveMode::Active, 0.002, false);
    assert!((rig.node.current_a() - 0.002).abs() < 1e-6);
}

#[test]
fn a_partial_reset_leaves_the_remaining_latch_as_the_fault() {
    let mut rig = Rig::new();
    rig.ms(ValveMode::Disabled, 0.0, true);
    // Silent controller: the deadman trips at 3 ms, the heartbeat at 100 ms.
    for _ in 0..110 {
        for _ in 0..10 {
            rig.node.step(&mut rig.link, rig.now);
            rig.now += rig.node.step_period();
        }
    }
    assert!(rig.node.deadman_latched() && rig.node.heartbeat_lost());
    let codes: Vec<FaultCode> = rig.emergencies().iter().map(|e| e.0).collect();
    assert_eq!(
        codes,
        [
            FaultCode::JOINT_COMMAND_TIMEOUT,
            FaultCode::JOINT_HEARTBEAT_LOST
        ]
    );
    // Commands again, but no heartbeat: the reset clears the deadman only.
    rig.ms(ValveMode::FaultReset, 0.0, false);
    assert!(!rig.node.deadman_latched());
    assert!(rig.node.heartbeat_lost());
    assert_eq!(rig.node.fault(), FaultCode::JOINT_HEARTBEAT_LOST);
    assert!(rig.emergencies().is_empty(), "nothing announced as cleared");
}
