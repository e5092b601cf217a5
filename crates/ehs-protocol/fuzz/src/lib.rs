//! Shared fuzz harness: turns fuzz input into a burst of CAN frames for the
//! given streams and runs each through `decode` and a `Receiver`.
//!
//! Input format, repeated until the input ends: one flags byte, one length
//! byte (taken modulo 10, so 0..=9 data bytes), then that many data bytes.
//! Flags: bit 0 extended, bit 1 remote, bit 2 reseal (recompute the CRC so
//! the content checks are reached), bit 3 use a neighbouring (wrong) ID,
//! bits 4..=7 select the stream.
//!
//! Oracles (a panic is a finding): decoding never panics; a decoded frame
//! re-encodes to exactly its own bytes; the receiver returns a message
//! exactly when `decode` accepts the frame, and only usable classes are
//! usable.

use ehs_protocol::{FrameView, ProtocolConfig, RawFrame, Receiver, Stream, decode, encode};

/// Runs the harness on `input` for frames of `streams` (not empty).
pub fn run(streams: &[Stream], input: &[u8]) {
    let cfg = ProtocolConfig::new(1.0);
    let mut receivers: Vec<Receiver> = streams.iter().map(|&s| Receiver::new(s, &cfg)).collect();
    let mut rest = input;
    while let [flags, len, tail @ ..] = rest {
        let len = usize::from(*len % 10).min(tail.len());
        let (data, next) = tail.split_at(len);
        rest = next;
        let index = usize::from(flags >> 4) % streams.len();
        check_one(&cfg, &mut receivers[index], *flags, data);
    }
}

fn check_one(cfg: &ProtocolConfig, rx: &mut Receiver, flags: u8, data: &[u8]) {
    let stream = rx.stream();
    let mut id = u32::from(cfg.id(stream));
    if flags & 0x08 != 0 {
        id ^= 1;
    }
    let mut bytes = data.to_vec();
    if let (true, Ok(fixed)) = (flags & 0x04 != 0, <[u8; 8]>::try_from(data)) {
        let mut frame = RawFrame {
            id: cfg.id(stream),
            len: 8,
            data: fixed,
        };
        if frame.reseal(cfg).is_ok() {
            bytes = frame.data.to_vec();
        }
    }
    let view = FrameView {
        id,
        extended: flags & 0x01 != 0,
        remote: flags & 0x02 != 0,
        data: &bytes,
    };
    let decoded = decode(view, cfg);
    if let Ok((msg, counter)) = decoded {
        assert!(!view.extended && !view.remote, "foreign frame accepted");
        match encode(&msg, counter, cfg) {
            Ok(frame) => {
                assert_eq!(u32::from(frame.id), id, "re-encoded on another ID");
                assert_eq!(&frame.data[..], &bytes[..], "decoding is not canonical");
            }
            Err(e) => panic!("decoded {msg:?} does not re-encode: {e}"),
        }
    }
    let reception = rx.check(view);
    let own_id = id == u32::from(cfg.id(stream));
    if own_id {
        assert_eq!(
            reception.message,
            decoded.ok().map(|(m, _)| m),
            "receiver and decode disagree ({:?})",
            reception.class
        );
    } else {
        assert!(reception.message.is_none(), "message from a foreign ID");
    }
    if reception.class.is_usable() {
        assert!(
            reception.message.is_some(),
            "usable class without a message"
        );
    }
}
