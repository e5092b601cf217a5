//! Per-cycle cost of the CAN path: one valve command and one sensor frame
//! encoded, sent, drained and classified, over the in-memory bus and, where
//! the kernel has CAN and `vcan0` is up, over SocketCAN.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use ehs_can::{CanBus, MemoryBus, SocketCanBus};
use ehs_link::{ControllerLink, JointNodeLink, controller_receive_ids, joint_receive_ids};
use ehs_protocol::{NodeState, ProtocolConfig, SensorFrame, SensorStatus, ValveMode};

const SENSOR: SensorFrame = SensorFrame {
    status: SensorStatus {
        deadman_latched: false,
        angle_fault: false,
        pressure_fault: false,
        valve_fault: false,
    },
    angle_rad: Some(0.1745),
    p1_pa: Some(5.17e6),
    p2_pa: Some(4.83e6),
};

/// One control cycle as both ends see it; returns the frames drained.
fn cycle<A: CanBus, B: CanBus>(
    controller: &mut ControllerLink<A>,
    node: &mut JointNodeLink<B>,
    now: Duration,
    spin: bool,
) -> usize {
    let sent = controller.send_command(black_box(0.0031), ValveMode::Active, NodeState::Running);
    black_box(sent).ok();
    let mut drained = 0;
    loop {
        let poll = node.poll(now);
        drained += poll.frames;
        if poll.command.is_some() || !spin {
            break;
        }
    }
    black_box(node.send_sensor(black_box(&SENSOR))).ok();
    loop {
        let poll = controller.poll(now);
        drained += poll.frames;
        if poll.sensor.is_some() || !spin {
            break;
        }
    }
    drained
}

fn memory(c: &mut Criterion) {
    let cfg = ProtocolConfig::new(0.01);
    let (a, b) = MemoryBus::pair(16);
    let mut controller = ControllerLink::new(a, &cfg).expect("valid config");
    let mut node = JointNodeLink::new(b, &cfg).expect("valid config");
    let mut now = Duration::ZERO;
    c.bench_function("can_path/memory: command + sensor, send + drain", |bench| {
        bench.iter(|| {
            now += Duration::from_millis(1);
            black_box(cycle(&mut controller, &mut node, now, false))
        })
    });
}

fn socketcan(c: &mut Criterion) {
    let iface = std::env::var("EHS_BENCH_IFACE").unwrap_or_else(|_| "vcan0".to_owned());
    let cfg = ProtocolConfig::new(0.01);
    let open = |ids| SocketCanBus::open(&iface, ids);
    let (a, b) = match (
        open(&controller_receive_ids(&cfg)),
        open(&joint_receive_ids(&cfg)),
    ) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(error), _) | (_, Err(error)) => {
            println!("can_path/socketcan: skipped: {error}");
            return;
        }
    };
    let mut controller = ControllerLink::new(a, &cfg).expect("valid config");
    let mut node = JointNodeLink::new(b, &cfg).expect("valid config");
    let mut now = Duration::ZERO;
    c.bench_function(
        &format!("can_path/socketcan {iface}: command + sensor, send + drain"),
        |bench| {
            bench.iter(|| {
                now += Duration::from_millis(1);
                black_box(cycle(&mut controller, &mut node, now, true))
            })
        },
    );
}

criterion_group!(benches, memory, socketcan);
criterion_main!(benches);
