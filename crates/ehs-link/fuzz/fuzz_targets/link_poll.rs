//! Any frames a bus can deliver (any ID, kind and length, with and without a valid
//! CRC), polled by both ends of the link: no panic, every frame counted exactly once,
//! polls bounded, and only usable data passed on.
//!
//! Input, repeated: one flags byte (bit 0 extended, bit 1 remote, bit 2 reseal, bit 3
//! poll after this frame, bits 4-7 the ID: one of the ten streams' or an unknown one),
//! one length byte (modulo 9), then that many data bytes.

#![no_main]

use std::time::Duration;

use ehs_can::embedded_can::Frame as _;
use ehs_can::{CanBus, ExtendedId, Frame, MemoryBus, StandardId};
use ehs_link::{ControllerLink, JointNodeLink, LinkCounters, MAX_FRAMES_PER_POLL};
use ehs_protocol::{ProtocolConfig, RawFrame, RxCounters, Stream};
use libfuzzer_sys::fuzz_target;

/// IDs the input chooses from: every stream's, and two that belong to none.
fn id_of(cfg: &ProtocolConfig, choice: u8) -> u16 {
    match Stream::ALL.get(usize::from(choice)) {
        Some(&s) => cfg.id(s),
        None if choice.is_multiple_of(2) => 0x555,
        None => 0x7FF,
    }
}

fn frame(cfg: &ProtocolConfig, flags: u8, data: &[u8]) -> Frame {
    let raw_id = id_of(cfg, flags >> 4);
    let standard = StandardId::new(raw_id).expect("11-bit");
    let mut bytes = [0u8; 8];
    bytes[..data.len()].copy_from_slice(data);
    if flags & 0x04 != 0 && data.len() == 8 {
        let mut raw = RawFrame {
            id: standard,
            data: bytes,
        };
        if raw.reseal(cfg).is_ok() {
            bytes = raw.data;
        }
    }
    let id: ehs_can::Id = if flags & 0x01 != 0 {
        ExtendedId::new(u32::from(raw_id)).expect("29-bit").into()
    } else {
        standard.into()
    };
    let frame = if flags & 0x02 != 0 {
        Frame::new_remote(id, data.len())
    } else {
        Frame::new(id, &bytes[..data.len()])
    };
    frame.expect("at most 8 bytes")
}

fn total(c: RxCounters) -> u64 {
    c.initial
        + c.ok
        + c.ok_some_lost
        + c.repeated
        + c.wrong_sequence
        + c.resync
        + c.bad_crc
        + c.bad_length
        + c.invalid
        + c.unknown_id
        + c.foreign
}

fn outside(l: LinkCounters) -> u64 {
    l.extended + l.unknown_id + l.other_stream
}

fuzz_target!(|input: &[u8]| {
    let cfg = ProtocolConfig::new(0.01);
    let (mut to_node, node_end) = MemoryBus::pair(512);
    let (mut to_controller, controller_end) = MemoryBus::pair(512);
    let mut node = JointNodeLink::new(node_end, &cfg).expect("valid");
    let mut controller = ControllerLink::new(controller_end, &cfg).expect("valid");
    let (mut to_node_sent, mut to_controller_sent) = (0u64, 0u64);
    let mut now = Duration::ZERO;
    let mut rest = input;
    while let [flags, len, tail @ ..] = rest {
        let len = usize::from(*len % 9).min(tail.len());
        let (data, next) = tail.split_at(len);
        rest = next;
        let f = frame(&cfg, *flags, data);
        to_node_sent += u64::from(to_node.send(&f).is_ok());
        to_controller_sent += u64::from(to_controller.send(&f).is_ok());
        if flags & 0x08 != 0 || rest.len() < 2 {
            now += Duration::from_micros(100);
            let p = node.poll(now);
            assert!(p.frames <= MAX_FRAMES_PER_POLL && p.rejected <= p.frames);
            if let Some(c) = p.command {
                assert!(c.current_a.abs() <= cfg.rated_current_a * (1.0 + 1e-9));
            }
            let p = controller.poll(now);
            assert!(p.frames <= MAX_FRAMES_PER_POLL);
            if let Some(s) = p.sensor {
                assert!(s.angle_rad.is_none_or(f64::is_finite));
            }
        }
    }
    // Drain what is left, then every frame is counted exactly once.
    loop {
        now += Duration::from_micros(100);
        let (a, b) = (node.poll(now), controller.poll(now));
        if !a.truncated && !b.truncated {
            break;
        }
    }
    for (rx, link, sent) in [
        (node.rx_totals(), node.link_counters(), to_node_sent),
        (
            controller.rx_totals(),
            controller.link_counters(),
            to_controller_sent,
        ),
    ] {
        assert_eq!(link.frames, sent);
        assert_eq!(total(rx) + outside(link), sent, "{rx:?} {link:?}");
    }
});
