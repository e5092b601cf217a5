//! Per-stream receive state machine (AUTOSAR E2E Profile 2 semantics).

use embedded_can::{Frame, Id};

use crate::codec::{self, PayloadError};
use crate::config::ProtocolConfig;
use crate::message::Message;
use crate::sequence::{Rules, Sequence};
use crate::stream::Stream;

/// How a received frame was classified.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Classification {
    /// First valid frame since creation or `reset`; sets the reference
    /// counter. Usable.
    Initial,
    /// Counter advanced by exactly 1 (15 -> 0 included). Usable.
    Ok,
    /// Counter advanced by 2..=`max_delta_counter`: `lost` frames are
    /// missing. Usable.
    OkSomeLost {
        /// Frames missing before this one.
        lost: u8,
    },
    /// Same counter as the last accepted frame: stale copy, not usable.
    Repeated,
    /// Counter outside the window (more than `max_delta_counter` ahead, or
    /// backwards): not usable. An isolated one leaves the reference (the
    /// stream re-synchronises from it only if the next frame continues it);
    /// one within `stray_interval_frames` of the last becomes the reference
    /// and the stream re-synchronises.
    WrongSequence,
    /// In sequence, but still within the `resync_frames` frames that must
    /// follow a confirmed jump: not usable yet.
    Resync,
    /// E2E CRC mismatch (corruption, or a frame of another stream put on
    /// this ID). Sequence state unchanged.
    BadCrc,
    /// Not 8 data bytes. Sequence state unchanged.
    BadLength,
    /// Valid CRC but a rejected value (reserved value, inverse mismatch,
    /// inconsistent fields). Sequence state unchanged.
    Invalid {
        /// DBC signal at fault.
        signal: &'static str,
    },
    /// Another CAN ID than this stream's. Sequence state unchanged.
    UnknownId,
    /// Extended (29-bit) or remote frame. Sequence state unchanged.
    Foreign,
}

impl Classification {
    /// Whether the frame's data may be used as fresh data.
    pub const fn is_usable(self) -> bool {
        matches!(self, Self::Initial | Self::Ok | Self::OkSomeLost { .. })
    }
}

/// Result of [`Receiver::check`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reception {
    /// The classification.
    pub class: Classification,
    /// The decoded message whenever ID, length, CRC and content were valid
    /// (also for `Repeated`, `WrongSequence` and `Resync`, so that e.g. an
    /// out-of-sequence e-stop can still be acted on). Use it as fresh data
    /// only if `class.is_usable()`.
    pub message: Option<Message>,
}

/// Frames seen per classification since creation (never reset).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct RxCounters {
    /// `Initial` frames.
    pub initial: u64,
    /// `Ok` frames.
    pub ok: u64,
    /// `OkSomeLost` frames.
    pub ok_some_lost: u64,
    /// Frames reported missing by `OkSomeLost`, by in-window steps during
    /// re-synchronisation and by the frame that confirms a jump.
    pub lost_frames: u64,
    /// `Repeated` frames.
    pub repeated: u64,
    /// `WrongSequence` frames.
    pub wrong_sequence: u64,
    /// `Resync` frames.
    pub resync: u64,
    /// `BadCrc` frames.
    pub bad_crc: u64,
    /// `BadLength` frames.
    pub bad_length: u64,
    /// `Invalid` frames.
    pub invalid: u64,
    /// `UnknownId` frames.
    pub unknown_id: u64,
    /// `Foreign` frames.
    pub foreign: u64,
}

/// Receive-side checker of one stream: frame kind, ID, length, E2E CRC,
/// content, then the alive counter. See `docs/protocol.md`.
#[derive(Clone, Debug)]
pub struct Receiver {
    stream: Stream,
    cfg: ProtocolConfig,
    rules: Rules,
    sequence: Sequence,
    counters: RxCounters,
}

impl Receiver {
    /// A receiver for `stream`, waiting for its first frame. Keeps a copy of
    /// `cfg`.
    pub fn new(stream: Stream, cfg: &ProtocolConfig) -> Self {
        Self {
            stream,
            cfg: *cfg,
            rules: Rules::new(cfg),
            sequence: Sequence::new(),
            counters: RxCounters::default(),
        }
    }

    /// The stream this receiver checks.
    pub fn stream(&self) -> Stream {
        self.stream
    }

    /// Forgets the sequence state (the next valid frame is `Initial`), e.g.
    /// after the peer rebooted. Counters are kept.
    pub fn reset(&mut self) {
        self.sequence = Sequence::new();
    }

    /// Per-class frame counts.
    pub fn counters(&self) -> RxCounters {
        self.counters
    }

    /// Checks one received frame (any [`embedded_can::Frame`]) and updates
    /// the sequence state.
    pub fn check<F: Frame>(&mut self, frame: &F) -> Reception {
        let (class, message, lost) = self.classify(frame);
        let c = &mut self.counters;
        c.lost_frames = c.lost_frames.wrapping_add(u64::from(lost));
        let slot = match class {
            Classification::Initial => &mut c.initial,
            Classification::Ok => &mut c.ok,
            Classification::OkSomeLost { .. } => &mut c.ok_some_lost,
            Classification::Repeated => &mut c.repeated,
            Classification::WrongSequence => &mut c.wrong_sequence,
            Classification::Resync => &mut c.resync,
            Classification::BadCrc => &mut c.bad_crc,
            Classification::BadLength => &mut c.bad_length,
            Classification::Invalid { .. } => &mut c.invalid,
            Classification::UnknownId => &mut c.unknown_id,
            Classification::Foreign => &mut c.foreign,
        };
        *slot = slot.wrapping_add(1);
        Reception { class, message }
    }

    /// The class, the message if valid, and the frames reported lost.
    fn classify<F: Frame>(&mut self, frame: &F) -> (Classification, Option<Message>, u8) {
        let id = match frame.id() {
            Id::Standard(id) if !frame.is_remote_frame() => id.as_raw(),
            _ => return (Classification::Foreign, None, 0),
        };
        if id != self.cfg.id(self.stream) {
            return (Classification::UnknownId, None, 0);
        }
        let (message, counter) = match codec::decode_payload(self.stream, frame.data(), &self.cfg) {
            Ok(ok) => ok,
            Err(e) => {
                let class = match e {
                    PayloadError::BadLength(_) => Classification::BadLength,
                    PayloadError::BadCrc => Classification::BadCrc,
                    PayloadError::InverseMismatch => Classification::Invalid {
                        signal: "SetPointInv",
                    },
                    PayloadError::Invalid(v) => Classification::Invalid { signal: v.signal },
                };
                return (class, None, 0);
            }
        };
        let (class, lost) = self.sequence.step(counter, self.rules);
        (class, Some(message), lost)
    }
}
