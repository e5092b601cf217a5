//! Both ends of the link over a `MemoryBus`.

use std::time::Duration;

use ehs_can::embedded_can::Frame as _;
use ehs_can::{
    BusError, BusState, CanBus, ExtendedId, Frame, Id, MemoryBus, MemoryBusEnd, StandardId,
};
use ehs_link::{
    ControllerLink, JointNodeLink, LinkError, MAX_FRAMES_PER_POLL, controller_receive_ids,
    joint_receive_ids,
};
use ehs_protocol::{
    Classification, EStop, EStopCause, EStopSource, EncodeError, FaultCode, Message, NodeState,
    ProtocolConfig, RawFrame, SensorFrame, SensorStatus, Stream, ValveMode, encode,
};

const RATED_A: f64 = 0.01;

fn cfg() -> ProtocolConfig {
    ProtocolConfig::new(RATED_A)
}

/// A controller and a node connected by one in-memory bus.
fn links() -> (ControllerLink<MemoryBusEnd>, JointNodeLink<MemoryBusEnd>) {
    let (a, b) = MemoryBus::pair(256);
    (
        ControllerLink::new(a, &cfg()).expect("valid config"),
        JointNodeLink::new(b, &cfg()).expect("valid config"),
    )
}

/// A node whose bus peer is a raw end, for injecting arbitrary frames.
fn node_with_injector() -> (JointNodeLink<MemoryBusEnd>, MemoryBusEnd) {
    let (raw, node) = MemoryBus::pair(256);
    (JointNodeLink::new(node, &cfg()).expect("valid config"), raw)
}

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

fn sensor(angle_rad: f64) -> SensorFrame {
    SensorFrame {
        status: SensorStatus::default(),
        angle_rad: Some(angle_rad),
        p1_pa: Some(5.2e6),
        p2_pa: Some(4.8e6),
    }
}

/// A protocol frame as it goes onto the bus.
fn on_bus(raw: &RawFrame) -> Frame {
    Frame::from_array(raw.id, raw.data)
}

fn frame(raw_id: u16, data: &[u8]) -> Frame {
    Frame::new(StandardId::new(raw_id).expect("valid id"), data).expect("fits")
}

#[test]
fn commands_and_sensor_frames_cross_with_their_arrival_time() {
    let (mut controller, mut node) = links();
    controller
        .send_command(0.004, ValveMode::Active, NodeState::Running)
        .expect("sent");
    let poll = node.poll(ms(7));
    assert_eq!(poll.frames, 1);
    assert_eq!(poll.rejected, 0);
    let command = poll.command.expect("a usable command");
    assert_eq!(command.mode, ValveMode::Active);
    assert!((command.current_a - 0.004).abs() < RATED_A / 16384.0);
    assert_eq!(command.ttl_ms, 3);
    let stamped = node.latest_command().expect("kept");
    assert_eq!(stamped.received_at, ms(7));
    assert_eq!(stamped.class, Classification::Initial);

    node.send_sensor(&sensor(0.1234)).expect("sent");
    node.send_sensor(&sensor(0.2)).expect("sent");
    let poll = controller.poll(ms(8));
    assert_eq!(poll.frames, 2);
    assert_eq!(poll.sensor.and_then(|s| s.angle_rad), Some(0.2));
    let latest = controller.latest_sensor().expect("kept");
    assert_eq!(latest.received_at, ms(8));
    assert_eq!(latest.class, Classification::Ok);
    assert_eq!(latest.value.p1_pa, Some(5.2e6));
    assert_eq!(controller.sent(Stream::ValveCommand), Some(1));
    assert_eq!(node.sent(Stream::Sensor), Some(2));
    assert_eq!(controller.sent(Stream::Sensor), None);

    // A fault reset followed by another command in one poll is not lost.
    controller
        .send_command(0.0, ValveMode::FaultReset, NodeState::Disarmed)
        .expect("sent");
    controller
        .send_command(0.002, ValveMode::Active, NodeState::Running)
        .expect("sent");
    let poll = node.poll(ms(8));
    assert!(poll.fault_reset);
    assert_eq!(poll.command.map(|c| c.mode), Some(ValveMode::Active));
    assert!(!node.poll(ms(9)).fault_reset);

    // Nothing pending: the poll changes nothing and keeps the old data.
    let poll = controller.poll(ms(9));
    assert_eq!((poll.frames, poll.sensor), (0, None));
    assert_eq!(
        controller.latest_sensor().map(|s| s.received_at),
        Some(ms(8))
    );
}

#[test]
fn every_kind_of_bad_frame_is_rejected_counted_and_ignored() {
    let cfg = cfg();
    let (mut node, mut raw) = node_with_injector();
    let command = |current_a, counter| {
        let msg = Message::ValveCommand(ehs_protocol::ValveCommand {
            mode: ValveMode::Active,
            current_a,
            ttl_ms: 3,
            supervisor: NodeState::Running,
        });
        encode(&msg, counter, &cfg).expect("encodes")
    };
    let genuine = command(0.001, 0);
    raw.send(&on_bus(&genuine)).expect("room");
    assert!(node.poll(ms(1)).command.is_some());

    let mut bad_crc = command(0.009, 1);
    bad_crc.data[3] ^= 0x04;
    let mut inverse = command(0.009, 1);
    inverse.data[2] ^= 0x01;
    inverse.reseal(&cfg).expect("known id");
    let mut other_stream = encode(&Message::Sensor(sensor(0.5)), 1, &cfg).expect("encodes");
    other_stream.id = StandardId::new(cfg.id(Stream::ValveCommand)).expect("valid");
    let full = command(0.009, 1);
    let injected = [
        on_bus(&bad_crc),
        on_bus(&inverse),
        on_bus(&other_stream),
        on_bus(&genuine), // replay: Repeated
        frame(0x100, &full.data[..7]),
        Frame::new_remote(StandardId::new(0x100).expect("valid"), 8).expect("fits"),
        Frame::new(ExtendedId::new(0x100).expect("valid"), &full.data).expect("fits"),
        frame(0x555, &full.data),
        frame(cfg.id(Stream::Sensor), &full.data),
    ];
    for f in &injected {
        raw.send(f).expect("room");
    }
    let poll = node.poll(ms(2));
    assert_eq!(poll.frames, injected.len());
    assert_eq!(poll.rejected, injected.len());
    assert_eq!(poll.command, None, "no rejected frame is a command");
    let kept = node.latest_command().expect("the genuine one");
    assert_eq!(kept.received_at, ms(1));

    let c = node.counters(Stream::ValveCommand).expect("received here");
    assert_eq!(c.initial, 1);
    assert_eq!(
        c.bad_crc, 2,
        "corrupted, and a sensor payload on the command ID"
    );
    assert_eq!(c.invalid, 1);
    assert_eq!(c.repeated, 1);
    assert_eq!(c.bad_length, 1);
    assert_eq!(c.foreign, 1, "remote frame");
    let l = node.link_counters();
    assert_eq!(l.frames, 1 + injected.len() as u64);
    assert_eq!((l.extended, l.unknown_id, l.other_stream), (1, 1, 1));
    assert_eq!(node.rx_totals().bad_crc, 2);

    // The next genuine frame is still in sequence.
    raw.send(&on_bus(&command(0.002, 1))).expect("room");
    let poll = node.poll(ms(3));
    assert!(poll.command.is_some());
    assert_eq!(
        node.latest_command().map(|c| c.class),
        Some(Classification::Ok)
    );
}

#[test]
fn heartbeats_carry_the_receive_error_counts() {
    let cfg = cfg();
    let (mut node, mut raw) = node_with_injector();
    let msg = |current_a| {
        Message::ValveCommand(ehs_protocol::ValveCommand {
            mode: ValveMode::Active,
            current_a,
            ttl_ms: 3,
            supervisor: NodeState::Running,
        })
    };
    // Counters 0, 0 (repeat), 3 (two lost), then three bad CRCs.
    for counter in [0, 0, 3] {
        let f = encode(&msg(0.001), counter, &cfg).expect("encodes");
        raw.send(&on_bus(&f)).expect("room");
    }
    for _ in 0..3 {
        let mut f = encode(&msg(0.001), 4, &cfg).expect("encodes");
        f.data[0] ^= 0x80;
        raw.send(&on_bus(&f)).expect("room");
    }
    node.poll(ms(1));
    node.send_heartbeat(NodeState::Running, FaultCode::NONE)
        .expect("sent");
    let sent = raw.try_recv().expect("ok").expect("a heartbeat");
    let (decoded, _) = ehs_protocol::decode(&sent, &cfg).expect("valid");
    let Message::Heartbeat(h) = decoded else {
        panic!("expected a heartbeat, got {decoded:?}");
    };
    assert_eq!(h.state, NodeState::Running);
    assert_eq!(
        (h.bad_crc_count, h.lost_count, h.sequence_error_count),
        (3, 2, 1)
    );
    assert!(!h.error_passive);

    node.bus().state_handle().set(BusState::ErrorPassive);
    node.send_heartbeat(NodeState::Fault, FaultCode::JOINT_COMMAND_TIMEOUT)
        .expect("passive nodes still send");
    let sent = raw.try_recv().expect("ok").expect("a heartbeat");
    let (decoded, _) = ehs_protocol::decode(&sent, &cfg).expect("valid");
    assert!(
        matches!(decoded, Message::Heartbeat(h) if h.error_passive && h.fault == FaultCode::JOINT_COMMAND_TIMEOUT)
    );
}

#[test]
fn estops_count_in_any_sequence_state_and_engaged_wins() {
    let cfg = cfg();
    let (mut node, mut raw) = node_with_injector();
    let estop = |engaged, counter| {
        let msg = Message::EStop(EStop {
            source: EStopSource::Operator,
            cause: EStopCause::OperatorRequest,
            engaged,
        });
        on_bus(&encode(&msg, counter, &cfg).expect("encodes"))
    };
    raw.send(&estop(false, 0)).expect("room");
    raw.send(&estop(true, 9)).expect("room"); // WrongSequence, still an e-stop
    raw.send(&estop(false, 10)).expect("room"); // Resync release
    let poll = node.poll(ms(4));
    let seen = poll.estop.expect("an e-stop");
    assert!(
        seen.engaged,
        "the engaged frame wins over the later release"
    );
    let last = node.estop(EStopSource::Operator).expect("recorded");
    assert!(!last.value.engaged);
    assert_eq!(last.class, Classification::Resync);
    assert_eq!(last.received_at, ms(4));
    assert_eq!(node.estop(EStopSource::ExternalButton), None);
    assert_eq!(poll.rejected, 2, "out-of-sequence frames are not usable");

    // The controller sees the joint's e-stop; its own is foreign to it.
    let (mut controller, mut joint) = links();
    joint
        .send_estop(EStopCause::CommandTimeout, true)
        .expect("sent");
    let poll = controller.poll(ms(5));
    assert_eq!(
        poll.estop.map(|e| (e.source, e.cause)),
        Some((EStopSource::JointNode, EStopCause::CommandTimeout))
    );
    controller
        .send_estop(EStopCause::SensorTimeout, true)
        .expect("sent");
    let poll = joint.poll(ms(6));
    assert_eq!(poll.estop.map(|e| e.source), Some(EStopSource::Controller));
}

#[test]
fn emergencies_and_heartbeats_reach_the_controller() {
    let (mut controller, mut node) = links();
    node.send_emergency(FaultCode::JOINT_COMMAND_TIMEOUT, [1, 2, 3, 4])
        .expect("sent");
    node.send_heartbeat(NodeState::Fault, FaultCode::JOINT_COMMAND_TIMEOUT)
        .expect("sent");
    let poll = controller.poll(ms(2));
    let e = poll.joint_emergency.expect("emergency");
    assert_eq!(
        (e.fault, e.data),
        (FaultCode::JOINT_COMMAND_TIMEOUT, [1, 2, 3, 4])
    );
    assert_eq!(
        poll.joint_heartbeat.map(|h| h.state),
        Some(NodeState::Fault)
    );
    assert_eq!(
        controller.joint_heartbeat().map(|h| h.received_at),
        Some(ms(2))
    );
    assert_eq!(
        controller.joint_emergency().map(|h| h.value.data),
        Some([1, 2, 3, 4])
    );

    controller
        .send_heartbeat(NodeState::Running, FaultCode::NONE)
        .expect("sent");
    controller
        .send_emergency(FaultCode::CTRL_LIMIT_TRIP, [0; 4])
        .expect("sent");
    let poll = node.poll(ms(3));
    assert_eq!(
        poll.controller_heartbeat.map(|h| h.state),
        Some(NodeState::Running)
    );
    assert_eq!(
        poll.controller_emergency.map(|e| e.fault),
        Some(FaultCode::CTRL_LIMIT_TRIP)
    );
    assert_eq!(
        node.controller_heartbeat().map(|h| h.received_at),
        Some(ms(3))
    );
}

#[test]
fn a_poll_drains_at_most_the_bound_and_reports_it() {
    let (mut controller, mut node) = links();
    let extra = 10;
    for _ in 0..MAX_FRAMES_PER_POLL + extra {
        node.send_sensor(&sensor(0.0)).expect("room");
    }
    let first = controller.poll(ms(1));
    assert_eq!(first.frames, MAX_FRAMES_PER_POLL);
    assert!(first.truncated);
    let second = controller.poll(ms(2));
    assert_eq!(second.frames, extra);
    assert!(!second.truncated);
    assert_eq!(controller.link_counters().truncated_polls, 1);
    let c = controller.counters(Stream::Sensor).expect("received");
    assert_eq!(c.initial + c.ok, (MAX_FRAMES_PER_POLL + extra) as u64);
}

#[test]
fn encode_and_bus_errors_are_reported_without_losing_sequence() {
    let (mut controller, mut node) = links();
    let error = controller
        .send_command(2.0 * RATED_A, ValveMode::Active, NodeState::Running)
        .expect_err("beyond 100 %");
    assert_eq!(
        error,
        LinkError::Encode {
            stream: "ValveCommand",
            source: EncodeError::OutOfRange { signal: "SetPoint" }
        }
    );
    assert_eq!(
        error.to_string(),
        "cannot encode ValveCommand: SetPoint is outside its valid range"
    );
    let error = controller
        .send_command(0.001, ValveMode::Disabled, NodeState::Running)
        .expect_err("non-zero set point while disabled");
    assert!(matches!(error, LinkError::Encode { .. }));
    controller
        .send_command(0.0, ValveMode::Disabled, NodeState::Disarmed)
        .expect("sent");
    controller
        .send_command(0.0, ValveMode::Disabled, NodeState::Disarmed)
        .expect("sent");
    node.poll(ms(1));
    let c = node.counters(Stream::ValveCommand).expect("received");
    assert_eq!(
        (c.initial, c.ok, c.lost_frames),
        (1, 1, 0),
        "failed encodes use no counter"
    );

    controller.bus().state_handle().set(BusState::BusOff);
    let error = controller
        .send_command(0.0, ValveMode::Disabled, NodeState::Disarmed)
        .expect_err("bus-off");
    assert!(matches!(error, LinkError::Bus(BusError::BusOff { .. })));
    assert_eq!(error.to_string(), "CAN interface mem-a is bus-off");
    controller.bus().state_handle().set(BusState::ErrorActive);
    controller
        .send_command(0.0, ValveMode::Disabled, NodeState::Disarmed)
        .expect("sent");
    node.poll(ms(2));
    let c = node.counters(Stream::ValveCommand).expect("received");
    assert_eq!(
        (c.ok_some_lost, c.lost_frames),
        (1, 1),
        "the refused frame shows as lost"
    );

    drop(node);
    let poll = controller.poll(ms(3));
    assert!(matches!(
        poll.bus_error,
        Some(BusError::Disconnected { .. })
    ));
    assert_eq!(controller.link_counters().bus_errors, 1);
}

#[test]
fn raw_frames_allow_fault_injection_on_the_node_side() {
    let (mut controller, mut node) = links();
    let msg = Message::Sensor(sensor(0.3));
    let mut corrupted = node.encode(&msg).expect("a node stream");
    corrupted.data[0] ^= 0x01;
    node.send_raw(&corrupted).expect("sent");
    node.send_sensor(&sensor(0.3)).expect("sent");
    let poll = controller.poll(ms(1));
    assert_eq!((poll.frames, poll.rejected), (2, 1));
    let c = controller.counters(Stream::Sensor).expect("received");
    assert_eq!((c.bad_crc, c.ok_some_lost, c.lost_frames), (1, 0, 0));
    assert_eq!(
        c.initial, 1,
        "counter 1 after a bad counter-0 frame is the first valid one"
    );
    assert_eq!(node.sent(Stream::Sensor), Some(2));
    let command = Message::ValveCommand(ehs_protocol::ValveCommand {
        mode: ValveMode::Disabled,
        current_a: 0.0,
        ttl_ms: 3,
        supervisor: NodeState::Disarmed,
    });
    assert_eq!(
        node.encode(&command),
        Err(LinkError::NotTransmitted {
            stream: "ValveCommand"
        })
    );
}

#[test]
fn invalid_configurations_are_refused() {
    let (a, _b) = MemoryBus::pair(4);
    let mut bad = cfg();
    bad.timing.valve_deadman_us = 500;
    let error = ControllerLink::new(a, &bad).expect_err("deadman below the period");
    assert_eq!(error.key, "bus.timing.valve_deadman_us");
}

#[test]
fn receive_id_lists_name_each_stream_in_both_id_spaces() {
    let cfg = cfg();
    let std = |raw| Id::Standard(StandardId::new(raw).expect("valid"));
    let ext = |raw| Id::Extended(ExtendedId::new(raw).expect("valid"));
    let node = joint_receive_ids(&cfg);
    assert_eq!(node.len(), 12);
    for raw in [0x100, 0x701, 0x081, 0x010, 0x011, 0x012] {
        assert!(
            node.contains(&std(raw)) && node.contains(&ext(u32::from(raw))),
            "{raw:#x}"
        );
    }
    assert!(!node.contains(&std(0x101)));
    let controller = controller_receive_ids(&cfg);
    for raw in [0x101, 0x702, 0x082, 0x010, 0x011, 0x013] {
        assert!(controller.contains(&std(raw)), "{raw:#x}");
    }
    assert!(!controller.contains(&std(0x100)));
}
