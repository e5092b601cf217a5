//! Tests of the configuration's accessors and validation rules.

use super::rules::undetected_counter_flip;
use super::*;

fn cfg() -> ProtocolConfig {
    ProtocolConfig::new(1.5)
}

#[test]
fn defaults_are_valid() {
    assert_eq!(cfg().validate(), Ok(()));
    assert_eq!(cfg().command_ttl_ms(), 3);
    assert_eq!(
        cfg().timeout(Stream::Sensor),
        Some(Duration::from_millis(3))
    );
    assert_eq!(cfg().period(Stream::EStopJoint), None);
}

#[test]
fn stream_of_finds_every_default_id_and_nothing_else() {
    let c = cfg();
    for s in Stream::ALL {
        assert_eq!(c.stream_of(u32::from(c.id(s))), Some(s));
    }
    assert_eq!(c.stream_of(0x555), None);
    assert_eq!(c.stream_of(0x1000_0010), None);
}

fn rejected(c: &ProtocolConfig) -> &'static str {
    match c.validate() {
        Err(e) => e.key,
        Ok(()) => panic!("config was accepted: {c:?}"),
    }
}

#[test]
fn rejects_bad_scalars() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let mut c = cfg();
        c.rated_current_a = bad;
        assert_eq!(rejected(&c), "bus.rated_current_a");
    }
    for bad in [0, 15] {
        let mut c = cfg();
        c.max_delta_counter = bad;
        assert_eq!(rejected(&c), "bus.max_delta_counter");
    }
    let mut c = cfg();
    c.resync_frames = 16;
    assert_eq!(rejected(&c), "bus.resync_frames");
    let mut c = cfg();
    c.stray_interval_frames = 0;
    assert_eq!(rejected(&c), "bus.stray_interval_frames");
}

#[test]
fn the_counter_window_is_bounded_by_every_timeout_in_periods() {
    let mut c = cfg();
    c.max_delta_counter = 4;
    let e = c
        .validate()
        .expect_err("4 periods exceed the 3 ms timeouts");
    assert_eq!(e.key, "bus.max_delta_counter");
    assert!(e.reason.contains("at most 3, the sensor timeout"), "{e}");
    c.timing.sensor_timeout_us = 4_000;
    let e = c.validate().expect_err("the deadman is still 3 ms");
    assert!(e.reason.contains("valve command timeout"), "{e}");
    c.timing.valve_deadman_us = 4_000;
    assert_eq!(c.validate(), Ok(()));
    c.timing.heartbeat_timeout_us = 60_000;
    let e = c.validate().expect_err("60 ms / 20 ms = 3 < 4");
    assert!(e.reason.contains("heartbeat timeout"), "{e}");
}

#[test]
fn rejects_id_above_11_bits() {
    let mut c = cfg();
    c.ids.heartbeat_joint = 0x800;
    assert_eq!(rejected(&c), "bus.ids.heartbeat_joint");
}

#[test]
fn rejects_duplicate_id_naming_both_keys() {
    let mut c = cfg();
    c.ids.sensor = c.ids.valve_command;
    let e = c.validate().unwrap_err();
    assert_eq!(e.key, "bus.ids.sensor");
    assert!(e.reason.contains("bus.ids.valve_command"), "{e}");
}

#[test]
fn rejects_estop_that_loses_arbitration() {
    let mut c = cfg();
    c.ids.estop_joint = 0x200; // above valve_command 0x100
    assert_eq!(rejected(&c), "bus.ids.estop_joint");
    let mut c = cfg();
    c.ids.heartbeat_controller = 0x0FF; // above e-stops, below control
    assert_eq!(rejected(&c), "bus.ids.valve_command");
}

#[test]
fn rejects_shared_data_id_at_any_counter() {
    let mut c = cfg();
    c.data_ids.valve_command = core::array::from_fn(|i| 0xB0 + i as u8);
    c.data_ids.sensor = [0xC7; 16];
    assert_eq!(
        c.validate(),
        Ok(()),
        "a consecutive list keeps 2-bit detection"
    );
    // Equal to valve_command at counter 7 only.
    c.data_ids.sensor = [0xB7; 16];
    let e = c.validate().unwrap_err();
    assert_eq!(e.key, "bus.data_ids.sensor");
    assert!(e.reason.contains("at counter 7"), "{e}");
    assert!(e.reason.contains("bus.data_ids.valve_command"), "{e}");
}

#[test]
fn rejects_data_ids_that_hide_a_two_bit_error() {
    // Alternating 0xC0/0xC3: flipping counter bit 0 also flips data ID
    // bits 0 and 1, which one more flip elsewhere can cancel.
    let mut c = cfg();
    c.data_ids.sensor = core::array::from_fn(|i| if i % 2 == 0 { 0xC0 } else { 0xC3 });
    let e = c.validate().unwrap_err();
    assert_eq!(e.key, "bus.data_ids.sensor");
    assert!(e.reason.contains("passes the CRC undetected"), "{e}");
    assert_eq!(
        undetected_counter_flip(&c.data_ids.sensor),
        Some((0, 8, 38))
    );
    assert_eq!(undetected_counter_flip(&[0x42; 16]), None);
}

type TimingCase = (fn(&mut Timing), &'static str);

#[test]
fn rejects_bad_timing() {
    let cases: [TimingCase; 8] = [
        (|t| t.sensor_period_us = 0, "bus.timing.sensor_period_us"),
        (|t| t.estop_period_us = 0, "bus.timing.estop_period_us"),
        (
            |t| t.sensor_timeout_us = 1000,
            "bus.timing.sensor_timeout_us",
        ),
        (|t| t.valve_deadman_us = 500, "bus.timing.valve_deadman_us"),
        (
            |t| t.heartbeat_timeout_us = 20_000,
            "bus.timing.heartbeat_timeout_us",
        ),
        (
            |t| t.sensor_timeout_us = 16_000,
            "bus.timing.sensor_timeout_us",
        ),
        (
            |t| t.valve_deadman_us = 2_500,
            "bus.timing.valve_deadman_us",
        ),
        (
            |t| {
                t.command_period_us = 20_000;
                t.valve_deadman_us = 256_000;
            },
            "bus.timing.valve_deadman_us",
        ),
    ];
    for (mutate, key) in cases {
        let mut c = cfg();
        mutate(&mut c.timing);
        assert_eq!(rejected(&c), key);
    }
}

/// Why a joint's data IDs are the list XOR (node id − 1) and not the list
/// plus (node id − 1): XOR keeps every difference between entries, on which
/// alone the detection of counter-bit flips depends; adding can carry and
/// change them.
#[test]
fn node_data_ids_keep_the_counter_flip_detection_of_the_list() {
    let counting: DataIdList = core::array::from_fn(|i| i as u8);
    assert_eq!(undetected_counter_flip(&counting), None);
    assert_eq!(
        undetected_counter_flip(&counting.map(|d| d + 1)),
        Some((0, 8, 38)),
        "adding 1 would break a valid list"
    );
    // Lists from a fixed pseudo-random sequence, valid or not: XOR with
    // every node's mask finds exactly the same undetected flip, if any.
    let mut x: u32 = 0x1234_5678;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        x as u8
    };
    let mut lists: Vec<DataIdList> = vec![counting, [0x42; 16]];
    lists.extend((0..40).map(|i| match i % 4 {
        // Few distinct entries, so that some lists are valid.
        0 => core::array::from_fn(|_| next() & 0xF0),
        1 => [next(); 16].map(|d| d ^ (next() & 0x01)),
        _ => core::array::from_fn(|_| next()),
    }));
    let valid = lists
        .iter()
        .filter(|l| undetected_counter_flip(l).is_none())
        .count();
    assert!(
        valid >= 3 && valid < lists.len(),
        "{valid} of {} valid",
        lists.len()
    );
    for list in &lists {
        for node_mask in 1..=3u8 {
            assert_eq!(
                undetected_counter_flip(&list.map(|d| d ^ node_mask)),
                undetected_counter_flip(list),
                "{list:02x?} ^ {node_mask}"
            );
        }
    }
}
