//! Shared fuzz harness: turns fuzz input into a burst of CAN frames for the
//! given streams and runs each through `decode` and a `Receiver`.
//!
//! Input format: one byte choosing the sequence settings (bits 0-1
//! `max_delta_counter` 1..=3, bits 2-5 `resync_frames`, bits 6-7
//! `stray_interval_frames` 1, 2, 16 or 255), then, repeated until the input
//! ends: one flags byte, one length byte (taken modulo 10, so 0..=9 data
//! bytes), then that many data bytes.
//! Flags: bit 0 extended, bit 1 remote, bit 2 reseal (recompute the CRC so
//! the content checks are reached), bit 3 use a neighbouring (wrong) ID,
//! bits 4..=7 select the stream.
//!
//! Oracles (a panic is a finding): decoding never panics; a decoded frame
//! re-encodes to exactly its own bytes; the receiver returns a message
//! exactly when `decode` accepts the frame, and only usable classes are
//! usable.

use ehs_protocol::embedded_can::{ExtendedId, Frame, Id, StandardId};
use ehs_protocol::{ProtocolConfig, RawFrame, Receiver, Stream, decode, encode};

/// A received frame as the fuzz input describes it: any kind, 0..=9 bytes.
struct FuzzFrame {
    id: Id,
    remote: bool,
    data: Vec<u8>,
}

impl Frame for FuzzFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        Some(Self {
            id: id.into(),
            remote: false,
            data: data.to_vec(),
        })
    }

    fn new_remote(id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        Some(Self {
            id: id.into(),
            remote: true,
            data: Vec::new(),
        })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        self.data.len()
    }

    fn data(&self) -> &[u8] {
        &self.data
    }
}

/// Runs the harness on `input` for frames of `streams` (not empty).
pub fn run(streams: &[Stream], input: &[u8]) {
    let Some((&settings, mut rest)) = input.split_first() else {
        return;
    };
    let mut cfg = ProtocolConfig::new(1.0);
    cfg.max_delta_counter = 1 + (settings & 0x03) % 3;
    cfg.resync_frames = (settings >> 2) & 0x0F;
    cfg.stray_interval_frames = [1, 2, 16, 255][usize::from(settings >> 6)];
    let mut receivers: Vec<Receiver> = streams.iter().map(|&s| Receiver::new(s, &cfg)).collect();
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
    let own_id = cfg.id(stream);
    let id = if flags & 0x08 != 0 {
        own_id ^ 1
    } else {
        own_id
    };
    // The default IDs, and their neighbours, are standard IDs.
    let standard = StandardId::new(id).expect("standard ID");
    let mut bytes = data.to_vec();
    if let (true, Ok(fixed)) = (flags & 0x04 != 0, <[u8; 8]>::try_from(data)) {
        let mut frame = RawFrame {
            id: StandardId::new(own_id).expect("standard ID"),
            data: fixed,
        };
        if frame.reseal(cfg).is_ok() {
            bytes = frame.data.to_vec();
        }
    }
    let extended = flags & 0x01 != 0;
    let remote = flags & 0x02 != 0;
    let frame = FuzzFrame {
        id: if extended {
            Id::Extended(ExtendedId::new(u32::from(id)).expect("below 0x800"))
        } else {
            Id::Standard(standard)
        },
        remote,
        data: if remote { Vec::new() } else { bytes.clone() },
    };
    let decoded = decode(&frame, cfg);
    if let Ok((msg, counter)) = decoded {
        assert!(!extended && !remote, "foreign frame accepted");
        match encode(&msg, counter, cfg) {
            Ok(frame) => {
                assert_eq!(frame.id.as_raw(), id, "re-encoded on another ID");
                assert_eq!(&frame.data[..], &bytes[..], "decoding is not canonical");
            }
            Err(e) => panic!("decoded {msg:?} does not re-encode: {e}"),
        }
    }
    let reception = rx.check(&frame);
    if id == own_id {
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
