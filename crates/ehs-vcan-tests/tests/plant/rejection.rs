//! Frames the node must reject over vcan0 (corrupted, replayed, short,
//! remote, extended, unknown, another stream's) are counted and never move
//! the valve.

use ehs_can::embedded_can::Frame as _;
use ehs_can::{CanBus, ExtendedId, Frame, SocketCanBus, StandardId};
use ehs_config::Config;
use ehs_protocol::{
    Message, ProtocolConfig, RawFrame, SensorFrame, SensorStatus, Stream, ValveMode, encode,
};
use ehs_rt::PeriodicTimer;
use ehs_vcan_tests::{VCAN0, read_trace};

use crate::commands::{command, on_bus, send_command};
use crate::node::{PERIOD, Plant, controller_link, stats, tmp, wait_for_plant};

/// A command for 80 % current with alive counter `counter`.
fn bad(counter: u8, cfg: &ProtocolConfig) -> RawFrame {
    command(ValveMode::Active, 0.008, counter, cfg)
}

/// Injected frame `kind` (0..=7), after the genuine `last` and with the
/// alive counter `next` where it has one.
fn injected(kind: u8, next: u8, last: &RawFrame, cfg: &ProtocolConfig) -> Frame {
    let cmd_id = StandardId::new(cfg.id(Stream::ValveCommand)).expect("valid");
    let ext_id = ExtendedId::new(u32::from(cfg.id(Stream::ValveCommand))).expect("valid");
    match kind {
        0 => {
            let mut f = bad(next, cfg);
            f.data[3] ^= 0x08; // one flipped bit
            on_bus(&f)
        }
        1 => {
            let mut f = bad(next, cfg);
            f.data[4] ^= 0x01; // inverse mismatch behind a valid CRC
            f.reseal(cfg).expect("known id");
            on_bus(&f)
        }
        2 => on_bus(last), // replay of the last genuine frame
        3 => Frame::new(cmd_id, &bad(next, cfg).data[..7]).expect("fits"), // short
        4 => Frame::new_remote(cmd_id, 8).expect("fits"),
        5 => Frame::new(ext_id, &bad(next, cfg).data).expect("fits"),
        6 => {
            Frame::new(StandardId::new(0x123).expect("valid"), &bad(next, cfg).data).expect("fits")
        }
        _ => {
            // A valid sensor frame put on the command ID.
            let sensor = Message::Sensor(SensorFrame {
                status: SensorStatus::default(),
                angle_rad: Some(0.1),
                p1_pa: Some(5e6),
                p2_pa: Some(5e6),
            });
            let mut f = encode(&sensor, next, cfg).expect("encodes");
            f.id = cmd_id;
            on_bus(&f)
        }
    }
}

#[test]
fn corrupted_replayed_short_and_foreign_frames_are_rejected_and_counted() {
    const EACH: u32 = 10;
    let cfg = ProtocolConfig::new(Config::default().plant.rated_current);
    let trace = tmp("reject-trace.csv");
    let stats_path = tmp("reject-stats.json");
    let plant = Plant::spawn(
        "reject",
        &[
            "--trace",
            trace.to_str().expect("utf-8"),
            "--stats",
            stats_path.to_str().expect("utf-8"),
        ],
    );
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);
    let mut bus = SocketCanBus::open(VCAN0, &[]).expect("send socket");
    // ehsd's schedule: a late period skips the deadlines it missed (never a burst).
    let period_ns = u64::try_from(PERIOD.as_nanos()).expect("fits");
    let mut timer = PeriodicTimer::start(period_ns).expect("clock");
    let mut counter = 0u8;
    // Genuine commands keep the valve disabled; every injected frame would
    // command 80 % current if it were accepted.
    let mut genuine = 0u64;
    let mut genuine_commands =
        |n: u32, bus: &mut SocketCanBus, counter: &mut u8, genuine: &mut u64| {
            for _ in 0..n {
                timer.wait().expect("clock");
                send_command(bus, ValveMode::Disabled, counter, &cfg);
                *genuine += 1;
            }
        };
    for _ in 0..EACH {
        for kind in 0..8 {
            let frame = command(ValveMode::Disabled, 0.0, counter, &cfg);
            genuine_commands(1, &mut bus, &mut counter, &mut genuine);
            let next = counter;
            let injected = injected(kind, next, &frame, &cfg);
            bus.send(&injected).expect("send");
        }
    }
    genuine_commands(20, &mut bus, &mut counter, &mut genuine);
    // Finally one stale frame far out of sequence: WrongSequence, and it
    // leaves the reference, so the genuine frames after it stay usable.
    let stale = bad((counter + 8) & 0x0F, &cfg);
    bus.send(&on_bus(&stale)).expect("send");
    genuine_commands(100, &mut bus, &mut counter, &mut genuine);
    plant.stop();

    let s = stats(&stats_path);
    let rx = &s["node"]["rx"]["ValveCommand"];
    let l = &s["node"]["link"];
    println!(
        "rejection over vcan0: node ValveCommand counters {rx}, link {l}, deadman trips {}",
        s["node"]["deadman_trips"]
    );
    let n = u64::from(EACH);
    assert_eq!(
        rx["bad_crc"],
        2 * n,
        "flipped bit, and a sensor frame on the command ID"
    );
    assert_eq!(rx["invalid"], n);
    assert_eq!(rx["repeated"], n);
    assert_eq!(rx["bad_length"], n);
    assert_eq!(rx["foreign"], n, "remote frames");
    assert_eq!(l["extended"], n);
    // The kernel filter (the node receives only its protocol IDs) drops the
    // unknown ID before the node sees it.
    assert_eq!(l["unknown_id"], 0);
    assert_eq!(rx["wrong_sequence"], 1, "the stale frame only");
    assert_eq!(rx["resync"], 0);
    assert_eq!(rx["ok_some_lost"], 0);
    let usable: u64 = ["initial", "ok"]
        .iter()
        .map(|k| rx[k].as_u64().expect("count"))
        .sum();
    assert_eq!(usable, genuine);

    // No injected frame moved the valve: no current at any node step.
    let trace = read_trace(&trace).expect("trace");
    let rows = trace.len();
    assert!(rows > 100, "{rows} trace rows");
    for row in &trace {
        let peak = row.peak_current_a;
        assert_eq!(peak, 0.0, "the valve moved: {row:?}");
    }
}
