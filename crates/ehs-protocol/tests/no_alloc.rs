//! A counting global allocator proves that encode, decode and the receiver allocate
//! nothing (they run on the 1 kHz real-time thread).

use ehs_alloc_count::allocations;

use ehs_protocol::{
    EStop, EStopCause, EStopSource, Message, NodeState, ProtocolConfig, Receiver, SensorFrame,
    SensorStatus, Stream, ValveCommand, ValveMode, decode, encode,
};

#[global_allocator]
static GLOBAL: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![0u8; 8]);
    assert!(allocations() > before);
    drop(v);
}

#[test]
fn encode_decode_and_receive_allocate_nothing() {
    let cfg = ProtocolConfig::new(0.01);
    let mut commands = Receiver::new(Stream::ValveCommand, &cfg);
    let mut sensors = Receiver::new(Stream::Sensor, &cfg);
    let before = allocations();
    let mut usable = 0u32;
    for k in 0..2000u32 {
        let counter = (k % 16) as u8;
        let command = Message::ValveCommand(ValveCommand {
            mode: ValveMode::Active,
            current_a: 0.004 * f64::from(k % 7) / 7.0,
            ttl_ms: 3,
            supervisor: NodeState::Running,
        });
        let sensor = Message::Sensor(SensorFrame {
            status: SensorStatus::default(),
            angle_rad: Some(0.1),
            p1_pa: Some(5.0e6),
            p2_pa: Some(4.0e6),
        });
        let estop = Message::EStop(EStop {
            source: EStopSource::Controller,
            cause: EStopCause::ALL[0],
            engaged: true,
        });
        for msg in [&command, &sensor, &estop] {
            let frame = encode(msg, counter, &cfg).expect("valid message");
            let (decoded, c) = decode(&frame, &cfg).expect("own frame decodes");
            assert_eq!(c, counter);
            assert_eq!(decoded.stream(), msg.stream());
        }
        let c = encode(&command, counter, &cfg).expect("valid");
        let s = encode(&sensor, counter, &cfg).expect("valid");
        usable += u32::from(commands.check(&c).class.is_usable());
        usable += u32::from(sensors.check(&s).class.is_usable());
    }
    let used = allocations() - before;
    assert_eq!(used, 0, "the protocol path allocated {used} times");
    assert_eq!(usable, 4000);
}

#[test]
fn strays_jumps_and_re_synchronisation_allocate_nothing() {
    let cfg = ProtocolConfig::new(0.01);
    let sensor = Message::Sensor(SensorFrame {
        status: SensorStatus::default(),
        angle_rad: Some(0.1),
        p1_pa: Some(5.0e6),
        p2_pa: Some(4.0e6),
    });
    let frames: [_; 16] =
        core::array::from_fn(|c| encode(&sensor, c as u8, &cfg).expect("valid message"));
    let mut rx = Receiver::new(Stream::Sensor, &cfg);
    let before = allocations();
    let mut counter = 0u8;
    for k in 0..4000u32 {
        // In sequence, with a stray (8 ahead) every 7th frame, a repeat every
        // 11th, a loss every 13th and a confirmed jump every 101st.
        counter = (counter + if k % 13 == 0 { 2 } else { 1 }) % 16;
        if k % 101 == 0 {
            counter = (counter + 6) % 16;
        }
        rx.check(&frames[usize::from(counter)]);
        if k % 7 == 0 {
            rx.check(&frames[usize::from((counter + 8) % 16)]);
        }
        if k % 11 == 0 {
            rx.check(&frames[usize::from(counter)]);
        }
        if k % 1000 == 999 {
            rx.reset();
        }
    }
    let used = allocations() - before;
    assert_eq!(used, 0, "the receiver allocated {used} times");
    let c = rx.counters();
    assert!(c.ok > 0 && c.ok_some_lost > 0 && c.repeated > 0, "{c:?}");
    assert!(
        c.wrong_sequence > 0 && c.resync > 0 && c.initial == 4,
        "{c:?}"
    );
}
