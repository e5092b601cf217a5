//! Encode + decode cost of each frame type, and of a receiver check.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ehs_protocol::{
    EStop, EStopCause, EStopSource, Emergency, FaultCode, Heartbeat, Message, Node, NodeState,
    ProtocolConfig, Receiver, SensorFrame, SensorStatus, ValveCommand, ValveMode, decode, encode,
};

fn samples() -> [(&'static str, Message); 5] {
    [
        (
            "valve_command",
            Message::ValveCommand(ValveCommand {
                mode: ValveMode::Active,
                current_a: 0.0123,
                ttl_ms: 3,
                supervisor: NodeState::Running,
            }),
        ),
        (
            "sensor",
            Message::Sensor(SensorFrame {
                status: SensorStatus::default(),
                angle_rad: Some(0.4321),
                p1_pa: Some(12.5e6),
                p2_pa: Some(3.2e6),
            }),
        ),
        (
            "estop",
            Message::EStop(EStop {
                source: EStopSource::Operator,
                cause: EStopCause::OperatorRequest,
                engaged: true,
            }),
        ),
        (
            "heartbeat",
            Message::Heartbeat(Heartbeat {
                node: Node::Joint,
                state: NodeState::Running,
                fault: FaultCode::NONE,
                bad_crc_count: 1,
                lost_count: 2,
                sequence_error_count: 0,
                error_passive: false,
            }),
        ),
        (
            "emergency",
            Message::Emergency(Emergency {
                node: Node::Controller,
                fault: FaultCode::CTRL_SENSOR_TIMEOUT,
                data: [1, 2, 3, 4],
            }),
        ),
    ]
}

fn codec(c: &mut Criterion) {
    let cfg = ProtocolConfig::new(0.05);
    for (name, msg) in samples() {
        c.bench_function(&format!("encode_decode/{name}"), |b| {
            let mut counter = 0u8;
            b.iter(|| {
                counter = (counter + 1) & 0x0F;
                let frame = encode(black_box(&msg), counter, &cfg);
                frame.map(|f| decode(black_box(&f), &cfg).is_ok())
            });
        });
        c.bench_function(&format!("receiver_check/{name}"), |b| {
            let frames: Vec<_> = (0..16)
                .filter_map(|counter| encode(&msg, counter, &cfg).ok())
                .collect();
            let mut rx = Receiver::new(msg.stream(), &cfg);
            let mut i = 0;
            b.iter(|| {
                i = (i + 1) % frames.len();
                rx.check(black_box(&frames[i])).class
            });
        });
    }
}

criterion_group!(benches, codec);
criterion_main!(benches);
