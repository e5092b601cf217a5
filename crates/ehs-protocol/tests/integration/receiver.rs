//! Receiver classification: sequence rules, re-synchronisation and every
//! kind of rejected frame.

use ehs_protocol::{
    Classification as C, EStop, EStopCause, EStopSource, FaultCode, Heartbeat, Message, Node,
    NodeState, ProtocolConfig, RawFrame, Receiver, RxCounters, SensorFrame, SensorStatus, Stream,
    ValveCommand, ValveMode, encode,
};

use ehs_protocol::embedded_can::ExtendedId;

use crate::common::{self, AnyFrame};

fn sensor_msg() -> Message {
    Message::Sensor(SensorFrame {
        status: SensorStatus::default(),
        angle_rad: Some(0.25),
        p1_pa: Some(1e6),
        p2_pa: None,
    })
}

fn command_msg() -> Message {
    Message::ValveCommand(ValveCommand {
        mode: ValveMode::Active,
        current_a: 0.5,
        ttl_ms: 3,
        supervisor: NodeState::Running,
    })
}

/// The frame of `msg` at every counter value.
fn frames(msg: &Message, cfg: &ProtocolConfig) -> [RawFrame; 16] {
    core::array::from_fn(|c| encode(msg, c as u8, cfg).unwrap_or_else(|e| panic!("{e}")))
}

/// Feeds the sensor frames with the given counters; returns the classes.
fn classes_with(cfg: &ProtocolConfig, counters: &[u8]) -> (Vec<C>, RxCounters) {
    let f = frames(&sensor_msg(), cfg);
    let mut rx = Receiver::new(Stream::Sensor, cfg);
    let classes = counters
        .iter()
        .map(|&c| rx.check(&f[usize::from(c)]).class)
        .collect();
    (classes, rx.counters())
}

fn classes(counters: &[u8]) -> Vec<C> {
    classes_with(&common::cfg(), counters).0
}

#[test]
fn first_frame_is_initial_then_in_sequence_frames_are_ok_across_the_wrap() {
    assert_eq!(
        classes(&[13, 14, 15, 0, 1]),
        [C::Initial, C::Ok, C::Ok, C::Ok, C::Ok]
    );
    let long: Vec<u8> = (0..100).map(|i| (i % 16) as u8).collect();
    let (got, counters) = classes_with(&common::cfg(), &long);
    assert!(got[1..].iter().all(|&c| c == C::Ok));
    assert_eq!(counters.initial, 1);
    assert_eq!(counters.ok, 99);
}

#[test]
fn usable_frames_carry_the_decoded_message() {
    let cfg = common::cfg();
    let f = frames(&sensor_msg(), &cfg);
    let mut rx = Receiver::new(Stream::Sensor, &cfg);
    for c in [0, 1, 3] {
        let r = rx.check(&f[c]);
        assert!(r.class.is_usable(), "{:?}", r.class);
        assert_eq!(r.message, Some(sensor_msg()));
    }
    let r = rx.check(&f[3]);
    assert_eq!(r.class, C::Repeated);
    assert!(!r.class.is_usable());
    assert_eq!(
        r.message,
        Some(sensor_msg()),
        "a repeat still shows its content"
    );
    let mut bad = f[4];
    bad.data[5] ^= 0x10;
    assert_eq!(rx.check(&bad).message, None);
}

#[test]
fn repeats_are_flagged_and_do_not_advance() {
    assert_eq!(
        classes(&[4, 4, 4, 5, 5, 6]),
        [
            C::Initial,
            C::Repeated,
            C::Repeated,
            C::Ok,
            C::Repeated,
            C::Ok
        ]
    );
}

#[test]
fn lost_one_two_three_and_ten_frames() {
    let lost = |n: u8| classes(&[0, 1, 1 + n + 1])[2];
    assert_eq!(lost(1), C::OkSomeLost { lost: 1 });
    assert_eq!(lost(2), C::OkSomeLost { lost: 2 });
    // Default max_delta_counter 3: a step of 4 is a sequence error.
    assert_eq!(lost(3), C::WrongSequence);
    assert_eq!(lost(10), C::WrongSequence);
    // Losses across the wrap: 14 -> 1 skips 15 and 0.
    assert_eq!(classes(&[13, 14, 1])[2], C::OkSomeLost { lost: 2 });
    let (_, counters) = classes_with(&common::cfg(), &[0, 2, 5]);
    assert_eq!(counters.ok_some_lost, 2);
    assert_eq!(counters.lost_frames, 3);
}

#[test]
fn max_delta_counter_is_configurable() {
    let mut cfg = common::cfg();
    cfg.max_delta_counter = 1;
    assert_eq!(classes_with(&cfg, &[0, 2]).0[1], C::WrongSequence);
    cfg.max_delta_counter = 14;
    assert_eq!(
        classes_with(&cfg, &[0, 11]).0[1],
        C::OkSomeLost { lost: 10 }
    );
    // A step of 15 is one step backwards, never a loss.
    assert_eq!(classes_with(&cfg, &[5, 4]).0[1], C::WrongSequence);
}

#[test]
fn backwards_jumps_are_wrong_sequence() {
    assert_eq!(classes(&[5, 4])[1], C::WrongSequence);
    assert_eq!(classes(&[5, 0])[1], C::WrongSequence);
    assert_eq!(classes(&[0, 8])[1], C::WrongSequence);
    assert_eq!(classes(&[2, 3, 15])[2], C::WrongSequence);
}

#[test]
fn resync_needs_resync_frames_in_sequence_frames() {
    // Default resync_frames = 2.
    assert_eq!(
        classes(&[0, 10, 11, 12, 13]),
        [C::Initial, C::WrongSequence, C::Resync, C::Resync, C::Ok]
    );
    // Repeats during resync neither count nor restart it.
    assert_eq!(
        classes(&[0, 10, 11, 11, 12, 13]),
        [
            C::Initial,
            C::WrongSequence,
            C::Resync,
            C::Repeated,
            C::Resync,
            C::Ok
        ]
    );
    // In-window losses count as progress (and as lost frames).
    let (got, counters) = classes_with(&common::cfg(), &[0, 10, 12, 13, 14]);
    assert_eq!(
        got,
        [C::Initial, C::WrongSequence, C::Resync, C::Resync, C::Ok]
    );
    assert_eq!(counters.lost_frames, 1);
    // Another jump restarts it from the new counter.
    assert_eq!(
        classes(&[0, 10, 11, 5, 6, 7, 8]),
        [
            C::Initial,
            C::WrongSequence,
            C::Resync,
            C::WrongSequence,
            C::Resync,
            C::Resync,
            C::Ok
        ]
    );
    let mut cfg = common::cfg();
    cfg.resync_frames = 0;
    assert_eq!(
        classes_with(&cfg, &[0, 10, 11]).0,
        [C::Initial, C::WrongSequence, C::Ok]
    );
}

#[test]
fn a_single_replayed_old_frame_costs_no_genuine_frame() {
    // Synced at 7, an old frame with counter 2 is replayed, then the genuine
    // stream goes on: the replay is a sequence error, the reference stays at
    // 7, and the next genuine frame is Ok.
    assert_eq!(
        classes(&[6, 7, 2, 8, 9]),
        [C::Initial, C::Ok, C::WrongSequence, C::Ok, C::Ok]
    );
}

#[test]
fn a_jump_confirmed_by_the_next_frame_re_synchronises_from_there() {
    // The sender really jumped (e.g. lost more than the window): 12 is out
    // of the window of 7, 13 continues 12, so the stream follows the new
    // sequence after resync_frames = 2 Resync frames, as before.
    assert_eq!(
        classes(&[6, 7, 12, 13, 14, 15]),
        [
            C::Initial,
            C::Ok,
            C::WrongSequence,
            C::Resync,
            C::Resync,
            C::Ok
        ]
    );
    // Two strays in a row are no isolated stray: the second becomes the
    // reference and the stream re-synchronises from it.
    assert_eq!(
        classes(&[6, 7, 12, 2, 3, 4, 5]),
        [
            C::Initial,
            C::Ok,
            C::WrongSequence,
            C::WrongSequence,
            C::Resync,
            C::Resync,
            C::Ok
        ]
    );
}

#[test]
fn corrupted_frames_are_bad_crc_and_do_not_advance() {
    let cfg = common::cfg();
    let f = frames(&sensor_msg(), &cfg);
    let mut rx = Receiver::new(Stream::Sensor, &cfg);
    assert_eq!(rx.check(&f[3]).class, C::Initial);
    let mut corrupt = f[4];
    corrupt.data[6] ^= 0x01;
    assert_eq!(rx.check(&corrupt).class, C::BadCrc);
    assert_eq!(rx.check(&f[4]).class, C::Ok);
    // A corrupted counter nibble is caught by the CRC too.
    let mut counter_hit = f[5];
    counter_hit.data[1] ^= 0x04;
    assert_eq!(rx.check(&counter_hit).class, C::BadCrc);
    assert_eq!(rx.check(&f[5]).class, C::Ok);
}

#[test]
fn frame_of_another_stream_on_this_id_fails_the_crc_at_every_counter() {
    // Same layout, different data ID: a controller heartbeat (or e-stop)
    // re-labelled with the joint node's ID.
    let cfg = common::cfg();
    let pairs = [
        (
            Message::Heartbeat(Heartbeat {
                node: Node::Controller,
                state: NodeState::Running,
                fault: FaultCode::NONE,
                bad_crc_count: 0,
                lost_count: 0,
                sequence_error_count: 0,
                error_passive: false,
            }),
            Stream::HeartbeatJoint,
        ),
        (
            Message::EStop(EStop {
                source: EStopSource::Controller,
                cause: EStopCause::LimitTrip,
                engaged: true,
            }),
            Stream::EStopJoint,
        ),
        (command_msg(), Stream::Sensor),
    ];
    for (msg, victim) in pairs {
        let mut rx = Receiver::new(victim, &cfg);
        for f in frames(&msg, &cfg) {
            let relabelled = RawFrame {
                id: common::standard_id(cfg.id(victim)),
                ..f
            };
            assert_eq!(rx.check(&relabelled).class, C::BadCrc, "{msg:?}");
        }
        assert_eq!(rx.counters().bad_crc, 16);
    }
}

#[test]
fn sender_with_other_data_ids_is_rejected_at_every_counter() {
    let receiver_cfg = common::cfg();
    let mut sender_cfg = common::cfg();
    sender_cfg.data_ids.sensor = [0xC5; 16];
    let mut rx = Receiver::new(Stream::Sensor, &receiver_cfg);
    for f in frames(&sensor_msg(), &sender_cfg) {
        assert_eq!(rx.check(&f).class, C::BadCrc);
    }
}

#[test]
fn other_ids_short_and_long_frames_extended_and_remote_frames() {
    let cfg = common::cfg();
    let f = frames(&sensor_msg(), &cfg);
    let mut rx = Receiver::new(Stream::Sensor, &cfg);
    assert_eq!(rx.check(&f[0]).class, C::Initial);
    let other = frames(&command_msg(), &cfg)[1];
    assert_eq!(rx.check(&other).class, C::UnknownId);
    let id = f[1].id;
    for len in [0, 1, 7, 9] {
        let data = [f[1].data.as_slice(), &[0]].concat();
        let wrong_length = AnyFrame::data(id, &data[..len]);
        assert_eq!(rx.check(&wrong_length).class, C::BadLength, "len {len}");
    }
    let extended = ExtendedId::new(u32::from(id.as_raw())).unwrap_or_else(|| panic!("{id:?}"));
    assert_eq!(
        rx.check(&AnyFrame::data(extended, &f[1].data)).class,
        C::Foreign
    );
    assert_eq!(rx.check(&AnyFrame::remote(id)).class, C::Foreign);
    // None of them advanced the sequence.
    assert_eq!(rx.check(&f[1]).class, C::Ok);
    let c = rx.counters();
    assert_eq!(
        (c.unknown_id, c.bad_length, c.foreign, c.initial, c.ok),
        (1, 4, 2, 1, 1)
    );
}

#[test]
fn valid_crc_with_invalid_content_is_invalid_and_does_not_advance() {
    let cfg = common::cfg();
    let f = frames(&command_msg(), &cfg);
    let mut rx = Receiver::new(Stream::ValveCommand, &cfg);
    assert_eq!(rx.check(&f[0]).class, C::Initial);
    let mut inverse = f[1];
    inverse.data[4] ^= 0x01;
    inverse.reseal(&cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        rx.check(&inverse).class,
        C::Invalid {
            signal: "SetPointInv"
        }
    );
    let mut mode = f[1];
    mode.data[1] = 0xF1;
    mode.reseal(&cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rx.check(&mode).class, C::Invalid { signal: "Mode" });
    assert_eq!(rx.check(&f[1]).class, C::Ok);
    assert_eq!(rx.counters().invalid, 2);
}

#[test]
fn counters_count_every_class_and_survive_reset() {
    let cfg = common::cfg();
    let f = frames(&sensor_msg(), &cfg);
    let mut rx = Receiver::new(Stream::Sensor, &cfg);
    let mut bad = f[2];
    bad.data[0] ^= 0x80;
    for frame in [f[0], f[1], f[1], bad, f[3], f[12], f[13], f[14], f[15]] {
        rx.check(&frame);
    }
    let expected = RxCounters {
        initial: 1,
        ok: 2,
        ok_some_lost: 1,
        lost_frames: 1,
        repeated: 1,
        wrong_sequence: 1,
        resync: 2,
        bad_crc: 1,
        ..RxCounters::default()
    };
    assert_eq!(rx.counters(), expected);
    rx.reset();
    assert_eq!(rx.check(&f[9]).class, C::Initial);
    assert_eq!(
        rx.counters(),
        RxCounters {
            initial: 2,
            ..expected
        }
    );
    assert_eq!(rx.stream(), Stream::Sensor);
}
