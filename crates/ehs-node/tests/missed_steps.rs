//! A node step loop that wakes late (`ehs_rt::PeriodicTimer` skips the deadlines that
//! passed): the node integrates the plant over the missed steps as stepping would, sends
//! at most one frame per stream afterwards, never a burst, and its deadman acts on its
//! own clock at the first step it runs.

mod common;

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ehs_can::{CanBus, MemoryBus, MemoryBusEnd};
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_model::PlantParams;
use ehs_node::node::{JointNode, NodeOptions, STEP};
use ehs_node::record::RecordingBus;
use ehs_node::run::{Served, TraceRow, TraceSink, Until, run_nodes};
use ehs_protocol::{FaultCode, Message, NodeState, ProtocolConfig, Stream, ValveMode, decode};
use ehs_rt::PeriodicTimer;

use common::StallingClock;

type NodeLink = JointNodeLink<RecordingBus<MemoryBusEnd>>;

fn node(plant: &PlantParams) -> (JointNode, NodeLink, ControllerLink<MemoryBusEnd>) {
    let cfg = ProtocolConfig::new(plant.rated_current);
    let node = JointNode::new(plant, &cfg, &NodeOptions::new(&cfg, 0.1)).expect("node");
    let (a, b) = MemoryBus::pair(4096);
    let link = JointNodeLink::new(RecordingBus::new(b, None), &cfg).expect("link");
    (node, link, ControllerLink::new(a, &cfg).expect("link"))
}

fn at(step: u64) -> Duration {
    STEP * u32::try_from(step).expect("fits")
}

/// Every message on the controller's end since the last call.
fn messages(controller: &mut ControllerLink<MemoryBusEnd>) -> Vec<Message> {
    let cfg = *controller.config();
    std::iter::from_fn(|| controller.bus_mut().try_recv().expect("bus"))
        .filter_map(|f| decode(&f, &cfg).ok().map(|(m, _)| m))
        .collect()
}

fn count(msgs: &[Message], stream: fn(&Message) -> bool) -> usize {
    msgs.iter().filter(|m| stream(m)).count()
}

#[test]
fn a_late_step_integrates_the_missed_steps_and_sends_one_frame_per_stream() {
    let plant = PlantParams {
        gravity_torque: 0.0,
        ..PlantParams::default()
    };
    let (mut a, mut a_link, mut a_ctl) = node(&plant);
    let (mut b, mut b_link, mut b_ctl) = node(&plant);
    // The same commands, one per millisecond: node `a` polls each as it comes; node
    // `b` sleeps 248 steps (24.8 ms) after its first step and finds them all at once.
    for k in 0..250u64 {
        if k % 10 == 0 {
            for ctl in [&mut a_ctl, &mut b_ctl] {
                ctl.send_command(0.002, ValveMode::Active, NodeState::Running)
                    .expect("room");
            }
        }
        a.step(&mut a_link, at(k));
        if k == 0 {
            b.step(&mut b_link, at(0));
        }
    }
    messages(&mut b_ctl);
    b.coast(248);
    b.step(&mut b_link, at(249));

    // The physics caught up: the same plant as stepping through (the current was the
    // same throughout).
    assert_eq!(a.plant_state(), b.plant_state());
    assert_eq!((a.stats().steps, b.stats().steps), (250, 250));
    assert!(a.plant_state().omega_rad_s > 0.1, "the joint moved");
    // The bus did not: one sensor frame for the 24 ticks passed, one heartbeat (the
    // tick at 20 ms), and the newest command in force.
    let sent = messages(&mut b_ctl);
    assert_eq!(count(&sent, |m| matches!(m, Message::Sensor(_))), 1);
    assert_eq!(count(&sent, |m| matches!(m, Message::Heartbeat(_))), 1);
    let s = b.stats();
    assert_eq!(
        (s.missed_steps, s.merged_sensor_frames, s.merged_heartbeats),
        (248, 23, 0)
    );
    assert_eq!(b.node_state(), NodeState::Running);
    assert!(!b.deadman_latched(), "the commands were on the bus in time");
}

#[test]
fn the_deadman_acts_on_the_nodes_own_clock_at_the_first_step_after_a_stall() {
    let (mut node, mut link, mut controller) = node(&PlantParams::default());
    controller
        .send_command(0.003, ValveMode::Active, NodeState::Running)
        .expect("room");
    node.step(&mut link, at(0));
    assert!((node.current_a() - 0.003).abs() < 1e-6);
    messages(&mut controller);
    // The process slept 5 ms: no command since, and the deadman (3 ms) is past.
    node.coast(50);
    node.step(&mut link, at(51));
    assert!(node.deadman_latched());
    assert_eq!(node.current_a(), 0.0);
    let emergency = messages(&mut controller).iter().find_map(|m| match m {
        Message::Emergency(e) => Some(*e),
        _ => None,
    });
    let e = emergency.expect("an emergency frame");
    assert_eq!(e.fault, FaultCode::JOINT_COMMAND_TIMEOUT);
    // 5.1 ms since the command was polled, by the node's clock; the tripping step
    // reports itself 5 ms late (from the first step it missed), in 0.1 ms.
    assert_eq!(u16::from_le_bytes([e.data[0], e.data[1]]), 5100);
    assert_eq!(e.data[3], 50);
}

#[test]
fn the_step_loop_skips_missed_deadlines_and_never_bursts() {
    let (node, link, mut controller) = node(&PlantParams::default());
    // A stall of 1.25 ms (twelve and a half steps, more than a sensor period) at every
    // 7th sleep.
    let clock = StallingClock::new(7, 1_250_000);
    let mut timer = PeriodicTimer::with_clock(&clock, 100_000).expect("timer");
    let (rows_tx, mut rows) = rtrb::RingBuffer::<TraceRow>::new(1 << 12);
    let trace = TraceSink::new(Some(rows_tx));
    let stop = AtomicBool::new(false);
    let until = Until {
        steps: Some(10_000),
        stop: &stop,
    };
    let mut served = [Served { node, link, trace }];
    let counters = run_nodes(&mut served, &mut timer, until).expect("loop");
    let [Served { node, link, .. }] = served;
    let s = node.stats();
    assert!(counters.overruns > 500, "{counters:?}");
    assert_eq!(s.missed_steps, counters.missed_deadlines);
    // Every step of the schedule was integrated, run or coasted over.
    assert_eq!(s.steps, counters.cycles + s.missed_steps);
    let sensor_ticks = s.steps.div_ceil(10);
    let sensors = link.sent(Stream::Sensor).expect("sent");
    assert_eq!(sensors + s.merged_sensor_frames, sensor_ticks);
    let heartbeats = link.sent(Stream::HeartbeatJoint).expect("sent");
    assert_eq!(heartbeats + s.merged_heartbeats, s.steps.div_ceil(200));
    assert!(
        s.merged_sensor_frames > 100,
        "ticks passed were merged: {s:?}"
    );
    // One trace row per sensor frame, each at the clock reading of the step that sent
    // it, no two at one wake-up: no frames back to back.
    let rows: Vec<TraceRow> = std::iter::from_fn(|| rows.pop().ok()).collect();
    assert_eq!(rows.len() as u64, sensors);
    assert!(rows.windows(2).all(|w| w[1].at > w[0].at));
    assert_eq!(messages(&mut controller).len() as u64, sensors + heartbeats);
}

#[test]
fn one_loop_steps_several_nodes_on_one_schedule_each_on_its_own_ids() {
    let plant = PlantParams::default();
    let base = ProtocolConfig::new(plant.rated_current);
    let mut served = Vec::new();
    let mut ends = Vec::new();
    for node_id in [1, 2] {
        let cfg = base.for_node(node_id).expect("node id");
        let node = JointNode::new(&plant, &cfg, &NodeOptions::new(&cfg, 0.1)).expect("node");
        let (a, b) = MemoryBus::pair(4096);
        let link = JointNodeLink::new(RecordingBus::new(b, None), &cfg).expect("link");
        let (rows_tx, rows) = rtrb::RingBuffer::<TraceRow>::new(1 << 10);
        let trace = TraceSink::new(Some(rows_tx));
        served.push(Served { node, link, trace });
        ends.push((ControllerLink::new(a, &cfg).expect("link"), rows, cfg));
    }
    let clock = StallingClock::new(7, 1_250_000);
    let mut timer = PeriodicTimer::with_clock(&clock, 100_000).expect("timer");
    let stop = AtomicBool::new(false);
    let until = Until {
        steps: Some(2_000),
        stop: &stop,
    };
    let counters = run_nodes(&mut served, &mut timer, until).expect("loop");
    assert!(counters.missed_deadlines > 0, "{counters:?}");
    let mut times = Vec::new();
    for (s, (controller, rows, cfg)) in served.iter().zip(&mut ends) {
        // Every node ran every step of the one schedule, coasted over the same misses.
        assert_eq!(
            s.node.stats().steps,
            counters.cycles + counters.missed_deadlines
        );
        assert_eq!(s.node.stats().missed_steps, counters.missed_deadlines);
        let at: Vec<Duration> = std::iter::from_fn(|| rows.pop().ok())
            .map(|r| r.at)
            .collect();
        assert!(at.len() > 100, "{} rows", at.len());
        times.push(at);
        // Its frames are on its own node id's IDs: the controller of that node id decodes
        // every one of them as a sensor frame or a heartbeat.
        let frames: Vec<_> =
            std::iter::from_fn(|| controller.bus_mut().try_recv().expect("bus")).collect();
        let sensors = frames
            .iter()
            .filter(|&f| matches!(decode(f, cfg), Ok((Message::Sensor(_), _))))
            .count() as u64;
        assert_eq!(sensors, s.link.sent(Stream::Sensor).expect("sent"));
        assert!(sensors > 100);
    }
    // Both nodes' steps are the same wake-ups: their sensor ticks carry the same times.
    assert_eq!(times[0], times[1]);
}
