//! Bit errors on the wire: every single-bit flip of every frame type, at
//! every counter value and over many payloads, is rejected by the CRC; so
//! is every double- and (with the default constant data IDs) triple-bit
//! flip.

use ehs_protocol::{DecodeError, Message, RawFrame, decode, encode};

use crate::common;

fn flip(frame: &RawFrame, bits: &[usize]) -> RawFrame {
    let mut f = *frame;
    for &bit in bits {
        f.data[bit / 8] ^= 1 << (bit % 8);
    }
    f
}

/// Checks every flip pattern from `patterns` on every message at every
/// counter; returns (patterns tried, rejected as BadCrc).
fn run(messages: &[Message], patterns: &[Vec<usize>]) -> (usize, usize) {
    let cfg = common::cfg();
    let (mut tried, mut rejected) = (0, 0);
    for msg in messages {
        for counter in 0..16 {
            let frame = encode(msg, counter, &cfg).unwrap_or_else(|e| panic!("{e}"));
            assert!(decode(&frame, &cfg).is_ok(), "clean frame rejected");
            for bits in patterns {
                tried += 1;
                match decode(&flip(&frame, bits), &cfg) {
                    Err(DecodeError::BadCrc { .. }) => rejected += 1,
                    other => panic!(
                        "flip of bits {bits:?} in {} counter {counter} ({:02x?}) gave {other:?}",
                        msg.stream().name(),
                        frame.data
                    ),
                }
            }
        }
    }
    (tried, rejected)
}

#[test]
fn every_single_bit_flip_of_every_frame_type_is_rejected() {
    let mut messages = common::edge_cases();
    for strategy_messages in [
        common::draw(common::valve_command(), 60),
        common::draw(common::sensor(), 60),
        common::draw(common::estop(), 60),
        common::draw(common::heartbeat(), 60),
        common::draw(common::emergency(), 60),
    ] {
        messages.extend(strategy_messages);
    }
    assert_eq!(messages.len(), 317, "docs/protocol.md quotes this number");
    let patterns: Vec<Vec<usize>> = (0..64).map(|b| vec![b]).collect();
    let (tried, rejected) = run(&messages, &patterns);
    assert_eq!(tried, messages.len() * 16 * 64);
    assert_eq!(
        rejected,
        tried,
        "{} of {tried} flips slipped through",
        tried - rejected
    );
}

#[test]
fn every_double_bit_flip_is_rejected() {
    let mut patterns = Vec::new();
    for a in 0..64 {
        for b in a + 1..64 {
            patterns.push(vec![a, b]);
        }
    }
    assert_eq!(patterns.len(), 2016);
    let messages = common::one_per_stream();
    let (tried, rejected) = run(&messages, &patterns);
    assert_eq!(tried, messages.len() * 16 * 2016);
    assert_eq!(rejected, tried);
}

#[test]
fn every_triple_bit_flip_is_rejected_with_default_data_ids() {
    let mut patterns = Vec::new();
    for a in 0..64 {
        for b in a + 1..64 {
            for c in b + 1..64 {
                patterns.push(vec![a, b, c]);
            }
        }
    }
    assert_eq!(patterns.len(), 41_664);
    // The CRC outcome does not depend on the payload layout, only on the
    // counter and the (here constant) data ID list: one stream per layout.
    let messages: Vec<_> = common::one_per_stream()
        .into_iter()
        .filter(|m| {
            matches!(
                m.stream(),
                ehs_protocol::Stream::ValveCommand
                    | ehs_protocol::Stream::Sensor
                    | ehs_protocol::Stream::EStopJoint
                    | ehs_protocol::Stream::HeartbeatJoint
                    | ehs_protocol::Stream::EmergencyJoint
            )
        })
        .collect();
    assert_eq!(messages.len(), 5);
    let (tried, rejected) = run(&messages, &patterns);
    assert_eq!(tried, 5 * 16 * 41_664);
    assert_eq!(rejected, tried);
}
