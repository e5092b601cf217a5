//! The joint node stepped in simulated time over a `MemoryBus`, against a
//! controller-side link the test drives by hand.

use std::time::Duration;

use ehs_can::embedded_can::Frame as _;
use ehs_can::{CanBus, MemoryBus, MemoryBusEnd, StandardId};
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_model::PlantParams;
use ehs_node::faults::FaultConfig;
use ehs_node::node::{JointNode, NodeOptions, STEP};
use ehs_node::record::RecordingBus;
use ehs_protocol::{
    EStopCause, EStopSource, FaultCode, Message, NodeState, ProtocolConfig, Stream, ValveCommand,
    ValveMode, decode, encode,
};

const ANGLE0_RAD: f64 = 0.2;

fn options(cfg: &ProtocolConfig, faults: FaultConfig, step: Duration) -> NodeOptions {
    NodeOptions {
        faults,
        step,
        ..NodeOptions::new(cfg, ANGLE0_RAD)
    }
}

struct Rig {
    node: JointNode,
    link: JointNodeLink<RecordingBus<MemoryBusEnd>>,
    controller: ControllerLink<MemoryBusEnd>,
    cfg: ProtocolConfig,
    step: u64,
}

impl Rig {
    fn new(plant: PlantParams, faults: FaultConfig) -> Self {
        Self::with_step(plant, faults, STEP)
    }

    fn with_step(plant: PlantParams, faults: FaultConfig, step: Duration) -> Self {
        let cfg = ProtocolConfig::new(plant.rated_current);
        let node = JointNode::new(&plant, &cfg, &options(&cfg, faults, step)).expect("valid node");
        let (a, b) = MemoryBus::pair(4096);
        Self {
            node,
            link: JointNodeLink::new(RecordingBus::new(b, None), &cfg).expect("valid"),
            controller: ControllerLink::new(a, &cfg).expect("valid"),
            cfg,
            step: 0,
        }
    }

    fn default() -> Self {
        Self::new(PlantParams::default(), FaultConfig::default())
    }

    fn now(&self) -> Duration {
        self.node.step_period() * self.step as u32
    }

    /// Runs `n` node steps.
    fn steps(&mut self, n: u64) {
        for _ in 0..n {
            let now = self.now();
            self.node.step(&mut self.link, now);
            self.step += 1;
        }
    }

    /// Sends one command, then runs `n` steps.
    fn command(&mut self, mode: ValveMode, current_a: f64, n: u64) {
        let supervisor = if mode == ValveMode::Active {
            NodeState::Running
        } else {
            NodeState::Disarmed
        };
        self.controller
            .send_command(current_a, mode, supervisor)
            .expect("room");
        self.steps(n);
    }

    /// Commands at 1 kHz for `ms` milliseconds.
    fn commands(&mut self, mode: ValveMode, current_a: f64, ms: u64) {
        let per_ms = (1_000_000 / self.node.step_period().as_nanos()) as u64;
        for _ in 0..ms {
            self.command(mode, current_a, per_ms);
        }
    }

    /// Every message the node sent since the last call, decoded.
    fn node_messages(&mut self) -> Vec<Message> {
        let mut out = Vec::new();
        while let Ok(Some(frame)) = self.controller.bus_mut().try_recv() {
            if let Ok((msg, _)) = decode(&frame, &self.cfg) {
                out.push(msg);
            }
        }
        out
    }
}

/// A protocol frame as it goes onto the bus.
fn on_bus(raw: &ehs_protocol::RawFrame) -> ehs_can::Frame {
    ehs_can::Frame::from_array(raw.id, raw.data)
}

fn emergencies(msgs: &[Message]) -> Vec<FaultCode> {
    msgs.iter()
        .filter_map(|m| match m {
            Message::Emergency(e) => Some(e.fault),
            _ => None,
        })
        .collect()
}

fn last_sensor(msgs: &[Message]) -> ehs_protocol::SensorFrame {
    msgs.iter()
        .rev()
        .find_map(|m| match m {
            Message::Sensor(s) => Some(*s),
            _ => None,
        })
        .expect("a sensor frame")
}

#[test]
fn sensor_frames_at_1_khz_and_heartbeats_every_20_ms() {
    let mut rig = Rig::default();
    rig.steps(1000); // 100 ms
    let msgs = rig.node_messages();
    let sensors = msgs
        .iter()
        .filter(|m| matches!(m, Message::Sensor(_)))
        .count();
    let heartbeats: Vec<NodeState> = msgs
        .iter()
        .filter_map(|m| match m {
            Message::Heartbeat(h) => Some(h.state),
            _ => None,
        })
        .collect();
    assert_eq!(sensors, 100);
    assert_eq!(heartbeats, [NodeState::Disarmed; 5]);
    assert!(
        !last_sensor(&msgs).status.deadman_latched,
        "no command yet: the deadman is not armed"
    );
    let s = msgs
        .iter()
        .find_map(|m| match m {
            Message::Sensor(s) => Some(*s),
            _ => None,
        })
        .expect("a sensor frame");
    // It starts at rest holding gravity: P1 - P2 = the holding pressure,
    // P1 + P2 = Ps.
    let p = PlantParams::default();
    let d = p.derived();
    let holding = d.load_torque_nm(ANGLE0_RAD, 0.0) / d.a1r;
    let (p1, p2) = (s.p1_pa.expect("p1"), s.p2_pa.expect("p2"));
    assert!((p1 + p2 - p.Ps).abs() <= 2e3, "{p1} + {p2}");
    assert!((p1 - p2 - holding).abs() <= 5e3, "{} vs {holding}", p1 - p2);
    assert!((s.angle_rad.expect("angle") - ANGLE0_RAD).abs() < 2e-3);
    assert_eq!(rig.link.sent(Stream::Sensor), Some(100));
}

#[test]
fn active_commands_drive_the_valve_and_the_plant_moves() {
    let mut rig = Rig::new(
        PlantParams {
            gravity_torque: 0.0,
            ..PlantParams::default()
        },
        FaultConfig::default(),
    );
    rig.commands(ValveMode::Active, 0.002, 200);
    assert_eq!(rig.node.node_state(), NodeState::Running);
    assert!((rig.node.current_a() - 0.002).abs() < 1e-6);
    let omega = rig.node.plant_state().omega_rad_s;
    assert!(
        omega > 0.5,
        "positive current opens the valve forwards: {omega}"
    );
    rig.commands(ValveMode::Hold, 0.0, 5);
    assert_eq!(
        (rig.node.node_state(), rig.node.current_a()),
        (NodeState::Holding, 0.0)
    );
    rig.commands(ValveMode::Disabled, 0.0, 5);
    assert_eq!(rig.node.node_state(), NodeState::Disarmed);
    assert_eq!(rig.node.stats().commands, 210);
}

#[test]
fn the_deadman_zeroes_the_current_within_3_ms_latches_and_reports() {
    let mut rig = Rig::default();
    rig.commands(ValveMode::Active, 0.003, 20);
    rig.node_messages();
    let last_command = rig.now() - STEP * 10;
    // Silence: step until the node trips.
    let mut tripped_at = None;
    for _ in 0..100 {
        let now = rig.now();
        rig.steps(1);
        if rig.node.deadman_latched() {
            tripped_at = Some(now);
            break;
        }
        assert!(
            (rig.node.current_a() - 0.003).abs() < 1e-6,
            "still driven at {now:?}"
        );
    }
    let tripped_at = tripped_at.expect("the deadman trips");
    let silent = tripped_at - last_command;
    // The step that would end within one step of the 3 ms deadline.
    assert_eq!(silent, Duration::from_micros(2900), "{silent:?}");
    assert_eq!(rig.node.current_a(), 0.0);
    assert_eq!(rig.node.mode(), ValveMode::Disabled);
    assert_eq!(rig.node.node_state(), NodeState::Fault);
    assert_eq!(rig.node.fault(), FaultCode::JOINT_COMMAND_TIMEOUT);

    rig.steps(30);
    let msgs = rig.node_messages();
    assert_eq!(
        emergencies(&msgs),
        [FaultCode::JOINT_COMMAND_TIMEOUT],
        "one emergency frame"
    );
    let data = msgs.iter().find_map(|m| match m {
        Message::Emergency(e) => Some(e.data),
        _ => None,
    });
    // us since the last command (2900); the polling and the tripping steps
    // ran on time.
    assert_eq!(data, Some([0x54, 0x0B, 0, 0]), "fault data");
    assert!(last_sensor(&msgs).status.deadman_latched);

    // Latched: Active commands do nothing, heartbeats say Fault.
    rig.commands(ValveMode::Active, 0.003, 30);
    assert_eq!(rig.node.current_a(), 0.0);
    let msgs = rig.node_messages();
    assert!(msgs.iter().any(|m| matches!(m, Message::Heartbeat(h) if h.state == NodeState::Fault && h.fault == FaultCode::JOINT_COMMAND_TIMEOUT)));
    assert_eq!(rig.node.stats().deadman_trips, 1);

    // Only an explicit fault reset clears it, and it does not energise.
    rig.commands(ValveMode::FaultReset, 0.0, 3);
    assert!(!rig.node.deadman_latched());
    assert_eq!(
        (rig.node.current_a(), rig.node.node_state()),
        (0.0, NodeState::Disarmed)
    );
    assert_eq!(rig.node.fault(), FaultCode::NONE);
    let msgs = rig.node_messages();
    assert_eq!(emergencies(&msgs), [FaultCode::NONE], "all faults cleared");
    assert!(!last_sensor(&msgs).status.deadman_latched);
    rig.commands(ValveMode::Active, 0.001, 3);
    assert!((rig.node.current_a() - 0.001).abs() < 1e-6);
}

#[test]
fn a_short_ttl_expires_before_the_deadman() {
    let mut rig = Rig::default();
    let msg = Message::ValveCommand(ValveCommand {
        mode: ValveMode::Active,
        current_a: 0.002,
        ttl_ms: 2,
        supervisor: NodeState::Running,
    });
    let frame = encode(&msg, 0, &rig.cfg).expect("encodes");
    rig.controller
        .bus_mut()
        .send(&on_bus(&frame))
        .expect("room");
    let sent_at = rig.now();
    let mut steps = 0;
    while !rig.node.deadman_latched() {
        rig.steps(1);
        steps += 1;
        assert!(steps < 100, "never tripped");
    }
    // Tripped in the step starting 1.9 ms after the poll that took the command.
    assert_eq!(STEP * (steps - 1), Duration::from_micros(1900));
    assert_eq!(rig.now() - STEP - sent_at, Duration::from_micros(1900));
}

#[test]
fn estops_latch_and_clear_only_after_release_and_fault_reset() {
    let mut rig = Rig::default();
    rig.commands(ValveMode::Active, 0.002, 5);
    let mut button = 0u8;
    let mut estop = |engaged, bus: &mut MemoryBusEnd| {
        let msg = Message::EStop(ehs_protocol::EStop {
            source: EStopSource::ExternalButton,
            cause: EStopCause::ButtonPressed,
            engaged,
        });
        let frame = encode(&msg, button, &ProtocolConfig::new(0.01)).expect("encodes");
        button = (button + 1) & 0x0F;
        bus.send(&on_bus(&frame)).expect("room");
    };
    estop(true, rig.controller.bus_mut());
    rig.commands(ValveMode::Active, 0.002, 5);
    assert_eq!(
        (rig.node.node_state(), rig.node.current_a()),
        (NodeState::EStop, 0.0)
    );
    assert_eq!(emergencies(&rig.node_messages()), [FaultCode::JOINT_ESTOP]);
    rig.commands(ValveMode::FaultReset, 0.0, 2);
    assert_eq!(
        rig.node.node_state(),
        NodeState::EStop,
        "still engaged: not cleared"
    );
    estop(false, rig.controller.bus_mut());
    rig.commands(ValveMode::Active, 0.002, 2);
    assert_eq!(
        rig.node.current_a(),
        0.0,
        "a release alone restarts nothing"
    );
    rig.commands(ValveMode::FaultReset, 0.0, 2);
    assert_eq!(rig.node.node_state(), NodeState::Disarmed);
    rig.commands(ValveMode::Active, 0.002, 2);
    assert_eq!(rig.node.node_state(), NodeState::Running);
    assert_eq!(rig.node.stats().estops, 1);
}

#[test]
fn rejected_frames_never_move_the_valve() {
    let mut rig = Rig::default();
    rig.commands(ValveMode::Disabled, 0.0, 3);
    let cfg = rig.cfg;
    let active = |counter| {
        let msg = Message::ValveCommand(ValveCommand {
            mode: ValveMode::Active,
            current_a: 0.008,
            ttl_ms: 3,
            supervisor: NodeState::Running,
        });
        encode(&msg, counter, &cfg).expect("encodes")
    };
    let mut bad_crc = active(3);
    bad_crc.data[4] ^= 0x10;
    let mut bad_inverse = active(3);
    bad_inverse.data[4] ^= 0x10;
    bad_inverse.reseal(&cfg).expect("known id");
    let id = StandardId::new(0x100).expect("valid");
    let bad = [
        on_bus(&bad_crc),
        on_bus(&bad_inverse),
        ehs_can::Frame::new(id, &active(3).data[..6]).expect("fits"),
        ehs_can::Frame::new_remote(id, 8).expect("fits"),
        on_bus(&active(2)), // stale counter: Repeated
    ];
    for frame in &bad {
        rig.controller.bus_mut().send(frame).expect("room");
        rig.steps(1);
        assert_eq!(rig.node.current_a(), 0.0);
    }
    let c = rig.link.counters(Stream::ValveCommand).expect("received");
    assert_eq!(
        (c.bad_crc, c.invalid, c.bad_length, c.foreign, c.repeated),
        (1, 1, 1, 1, 1)
    );
    assert_eq!(rig.node.stats().commands, 3);
}

#[test]
fn the_dead_time_delays_what_the_node_reports() {
    let plant = PlantParams {
        dead_time_s: 0.02,
        gravity_torque: 0.0,
        ..PlantParams::default()
    };
    let mut rig = Rig::new(plant, FaultConfig::default());
    let mut truth = Vec::new();
    let mut reported = Vec::new();
    for _ in 0..100 {
        rig.controller
            .send_command(0.002, ValveMode::Active, NodeState::Running)
            .expect("room");
        for _ in 0..10 {
            let now = rig.now();
            if let Some(t) = rig.node.step(&mut rig.link, now) {
                truth.push(t.state.theta_rad);
            }
            rig.step += 1;
        }
        reported.push(last_sensor(&rig.node_messages()).angle_rad.expect("angle"));
    }
    assert!(truth[99] - truth[0] > 0.05, "the joint moved");
    for k in 20..100 {
        assert!((reported[k] - truth[k - 20]).abs() <= 0.5e-4, "sample {k}");
    }
    for r in &reported[..20] {
        assert!(
            (r - ANGLE0_RAD).abs() <= 0.5e-4,
            "before the delay filled: the initial angle"
        );
    }
}

#[test]
fn silent_and_dropping_nodes_are_seen_by_the_controller() {
    let faults = FaultConfig {
        drop_every: 5,
        silent_after: Some(Duration::from_millis(50)),
        ..FaultConfig::default()
    };
    let mut rig = Rig::new(PlantParams::default(), faults);
    rig.steps(1000); // 100 ms
    rig.controller.poll(rig.now());
    let c = rig.controller.counters(Stream::Sensor).expect("received");
    assert_eq!(
        c.initial + c.ok + c.ok_some_lost,
        40,
        "50 frames in 50 ms, every 5th dropped"
    );
    // The last dropped frame was the last one: no later frame reveals it.
    assert_eq!((c.ok_some_lost, c.lost_frames), (9, 9));
    let f = rig.node.fault_stats();
    assert_eq!(f.dropped, 10);
    assert_eq!(
        f.silenced,
        50 + 2,
        "sensor frames of 50..100 ms and heartbeats at 60 and 80 ms"
    );
    assert_eq!(
        rig.controller
            .counters(Stream::HeartbeatJoint)
            .map(|c| c.initial + c.ok),
        Some(3)
    );
}

#[test]
fn one_millisecond_steps_keep_the_deadman_within_3_ms_of_the_bus() {
    let mut rig = Rig::with_step(
        PlantParams::default(),
        FaultConfig::default(),
        Duration::from_millis(1),
    );
    rig.commands(ValveMode::Active, 0.003, 20);
    // The last command was polled at the start of the last step, and was on
    // the bus at most one step (1 ms) earlier.
    let polled = rig.now() - Duration::from_millis(1);
    while !rig.node.deadman_latched() {
        assert!((rig.node.current_a() - 0.003).abs() < 1e-6);
        rig.steps(1);
        assert!(
            rig.now() - polled < Duration::from_millis(10),
            "never tripped"
        );
    }
    let tripped = rig.now() - Duration::from_millis(1);
    assert_eq!(tripped - polled, Duration::from_millis(2));
    assert_eq!(rig.node.current_a(), 0.0);
    let sensors = rig
        .node_messages()
        .iter()
        .filter(|m| matches!(m, Message::Sensor(_)))
        .count();
    assert_eq!(sensors, 22, "still one sensor frame per 1 ms step");
}

#[test]
fn invalid_steps_and_deadmen_are_refused() {
    let plant = PlantParams::default();
    let cfg = ProtocolConfig::new(plant.rated_current);
    for us in [50, 150, 2000] {
        let o = options(&cfg, FaultConfig::default(), Duration::from_micros(us));
        let error = JointNode::new(&plant, &cfg, &o).expect_err("invalid step");
        assert!(error.to_string().contains("node step"), "{us}: {error}");
    }
    let mut o = options(&cfg, FaultConfig::default(), Duration::from_millis(1));
    o.deadman = Duration::from_millis(2);
    let error = JointNode::new(&plant, &cfg, &o).expect_err("deadman below 3 steps");
    assert!(
        error.to_string().contains("at least 3 node steps"),
        "{error}"
    );
}

#[test]
fn one_stray_or_late_frame_costs_at_most_one_command_and_the_deadman_holds() {
    // The default deadman (3 ms) allows two missing commands at 1 kHz. A
    // stale frame far out of sequence (counter 12 after 2) is WrongSequence
    // and leaves the reference, so the next genuine frame is Ok; a frame
    // delivered one late (26 before 25, well after the stray) costs only
    // itself.
    let mut rig = Rig::default();
    let cfg = rig.cfg;
    let command = |counter| {
        let msg = Message::ValveCommand(ValveCommand {
            mode: ValveMode::Active,
            current_a: 0.002,
            ttl_ms: 3,
            supervisor: NodeState::Running,
        });
        on_bus(&encode(&msg, counter, &cfg).expect("encodes"))
    };
    let mut order: Vec<u8> = (0..40u8).map(|i| i % 16).collect();
    order.swap(25, 26);
    order.insert(3, 12);
    for counter in order {
        rig.controller
            .bus_mut()
            .send(&command(counter))
            .expect("room");
        rig.steps(10);
        assert!(
            !rig.node.deadman_latched(),
            "tripped after counter {counter}"
        );
        assert!((rig.node.current_a() - 0.002).abs() < 1e-6);
    }
    let c = rig.link.counters(Stream::ValveCommand).expect("received");
    assert_eq!(
        (c.initial, c.ok, c.ok_some_lost, c.wrong_sequence, c.resync),
        (1, 37, 1, 2, 0),
        "{c:?}"
    );
    assert_eq!(rig.node.stats().commands, 39);
    assert_eq!(rig.node.stats().deadman_trips, 0);
}

#[test]
fn the_emergency_reports_how_late_the_node_itself_ran() {
    let mut rig = Rig::default();
    rig.commands(ValveMode::Active, 0.001, 5);
    let last_command = rig.now() - STEP * 10;
    rig.node_messages();
    // The node's next step (nominally at the end of the last command's
    // millisecond) runs 2 ms late, as in a stalled process: 3 ms after the
    // last command it is past the deadline and trips at once.
    let now = rig.now() + Duration::from_millis(2);
    rig.node.step(&mut rig.link, now);
    assert!(rig.node.deadman_latched());
    let data = rig
        .node_messages()
        .iter()
        .find_map(|m| match m {
            Message::Emergency(e) => Some(e.data),
            _ => None,
        })
        .expect("an emergency");
    let silent = u16::from_le_bytes([data[0], data[1]]);
    assert_eq!(u128::from(silent), (now - last_command).as_micros());
    assert_eq!((silent, data[2], data[3]), (3000, 0, 20), "{data:?}");
}

#[test]
fn a_fault_reset_followed_by_a_command_in_the_same_step_is_not_lost() {
    let mut rig = Rig::default();
    rig.commands(ValveMode::Active, 0.002, 5);
    rig.steps(40);
    assert!(rig.node.deadman_latched());
    rig.controller
        .send_command(0.0, ValveMode::FaultReset, NodeState::Disarmed)
        .expect("room");
    rig.command(ValveMode::Active, 0.002, 1);
    assert!(!rig.node.deadman_latched());
    assert!(
        (rig.node.current_a() - 0.002).abs() < 1e-6,
        "reset, then the newer command"
    );
}
