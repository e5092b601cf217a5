//! Routing of received frames to the per-stream receivers, and the frames
//! that belong to no receiver.

use ehs_can::embedded_can::Frame as _;
use ehs_can::{ExtendedId, Frame, Id, StandardId};
use ehs_protocol::{ProtocolConfig, Receiver, Reception, RxCounters, Stream};

/// Frames a link saw that no receiver classified, and its poll statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct LinkCounters {
    /// Frames drained from the bus, of any kind.
    pub frames: u64,
    /// Extended (29-bit) frames, whatever their ID: not part of the protocol.
    pub extended: u64,
    /// Standard frames whose ID belongs to no stream.
    pub unknown_id: u64,
    /// Frames of a protocol stream this endpoint does not receive, e.g. its
    /// own stream sent by another node.
    pub other_stream: u64,
    /// Receive errors the bus reported.
    pub bus_errors: u64,
    /// Polls that stopped at `MAX_FRAMES_PER_POLL` frames.
    pub truncated_polls: u64,
}

/// The receivers of the `N` streams one endpoint listens to.
#[derive(Clone, Debug)]
pub(crate) struct StreamReceivers<const N: usize> {
    receivers: [Receiver; N],
    ids: [u16; N],
    cfg: ProtocolConfig,
    counters: LinkCounters,
}

impl<const N: usize> StreamReceivers<N> {
    pub(crate) fn new(streams: [Stream; N], cfg: &ProtocolConfig) -> Self {
        Self {
            receivers: streams.map(|s| Receiver::new(s, cfg)),
            ids: streams.map(|s| cfg.id(s)),
            cfg: *cfg,
            counters: LinkCounters::default(),
        }
    }

    /// Classifies one received frame; `None` if no receiver of this endpoint
    /// takes its ID (counted in [`LinkCounters`]).
    pub(crate) fn route(&mut self, frame: &Frame) -> Option<Reception> {
        self.counters.frames += 1;
        let Id::Standard(id) = frame.id() else {
            self.counters.extended += 1;
            return None;
        };
        let id = id.as_raw();
        match self.ids.iter().position(|&own| own == id) {
            Some(i) => Some(self.receivers[i].check(frame)),
            None => {
                if self.cfg.stream_of(u32::from(id)).is_some() {
                    self.counters.other_stream += 1;
                } else {
                    self.counters.unknown_id += 1;
                }
                None
            }
        }
    }

    pub(crate) fn note_bus_error(&mut self) {
        self.counters.bus_errors += 1;
    }

    pub(crate) fn note_truncated(&mut self) {
        self.counters.truncated_polls += 1;
    }

    pub(crate) fn link_counters(&self) -> LinkCounters {
        self.counters
    }

    pub(crate) fn counters(&self, stream: Stream) -> Option<RxCounters> {
        self.receivers
            .iter()
            .find(|r| r.stream() == stream)
            .map(Receiver::counters)
    }

    /// The sum of every receiver's counters.
    pub(crate) fn totals(&self) -> RxCounters {
        self.receivers
            .iter()
            .map(Receiver::counters)
            .fold(RxCounters::default(), add)
    }

    /// Bad-CRC, lost and sequence-error counts for a heartbeat, modulo 256.
    pub(crate) fn heartbeat_counts(&self) -> (u8, u8, u8) {
        let t = self.totals();
        let low_byte = |x: u64| (x & 0xFF) as u8;
        (
            low_byte(t.bad_crc),
            low_byte(t.lost_frames),
            low_byte(t.repeated.wrapping_add(t.wrong_sequence)),
        )
    }
}

fn add(a: RxCounters, b: RxCounters) -> RxCounters {
    RxCounters {
        initial: a.initial.wrapping_add(b.initial),
        ok: a.ok.wrapping_add(b.ok),
        ok_some_lost: a.ok_some_lost.wrapping_add(b.ok_some_lost),
        lost_frames: a.lost_frames.wrapping_add(b.lost_frames),
        repeated: a.repeated.wrapping_add(b.repeated),
        wrong_sequence: a.wrong_sequence.wrapping_add(b.wrong_sequence),
        resync: a.resync.wrapping_add(b.resync),
        bad_crc: a.bad_crc.wrapping_add(b.bad_crc),
        bad_length: a.bad_length.wrapping_add(b.bad_length),
        invalid: a.invalid.wrapping_add(b.invalid),
        unknown_id: a.unknown_id.wrapping_add(b.unknown_id),
        foreign: a.foreign.wrapping_add(b.foreign),
    }
}

/// The kernel receive filter list for an endpoint receiving `streams`: each
/// stream's standard ID, and the same number as a 29-bit ID, so that an
/// extended frame on a protocol ID reaches the link and is counted.
pub(crate) fn receive_ids(streams: &[Stream], cfg: &ProtocolConfig) -> Vec<Id> {
    let standard = streams
        .iter()
        .filter_map(|&s| StandardId::new(cfg.id(s)).map(Id::Standard));
    let extended = streams
        .iter()
        .filter_map(|&s| ExtendedId::new(u32::from(cfg.id(s))).map(Id::Extended));
    standard.chain(extended).collect()
}
