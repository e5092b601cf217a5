//! The alive-counter rules of one stream: AUTOSAR E2E Profile 2's
//! `MaxDeltaCounter` window, with a tolerant reaction to an isolated frame
//! outside it. See `docs/protocol.md` ("Receiver").

use crate::config::ProtocolConfig;
use crate::receiver::Classification;

/// The `[bus]` settings the alive-counter rules follow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Rules {
    /// Largest accepted step (`max_delta_counter`).
    window: u8,
    /// In-window frames a new sequence needs before it is trusted.
    resync_frames: u8,
    /// In-sequence frames needed since the last tolerated stray before
    /// another one is tolerated (`stray_interval_frames`).
    stray_interval: u8,
}

impl Rules {
    pub(crate) fn new(cfg: &ProtocolConfig) -> Self {
        Self {
            window: cfg.max_delta_counter,
            resync_frames: cfg.resync_frames,
            stray_interval: cfg.stray_interval_frames,
        }
    }
}

/// The sequence state of one stream. `Copy`, four bytes, no heap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Sequence {
    /// Counter of the last frame that advanced the sequence; `None` before
    /// the first valid frame.
    last: Option<u8>,
    /// In-window frames still needed before the stream is trusted again
    /// (after a jump); 0 = trusted.
    untrusted: u8,
    /// Counter of the tolerated out-of-window frame since `last`: the start
    /// of a new sequence if the next frame continues it, a stray otherwise.
    stray: Option<u8>,
    /// Frames that advanced the sequence since the last out-of-window
    /// frame, saturating.
    since_stray: u8,
}

/// Alive-counter step from `from` to `to`, modulo 16.
const fn delta(from: u8, to: u8) -> u8 {
    to.wrapping_sub(from) & 0x0F
}

impl Sequence {
    /// Waiting for the first frame.
    pub(crate) const fn new() -> Self {
        Self {
            last: None,
            untrusted: 0,
            stray: None,
            since_stray: u8::MAX,
        }
    }

    /// Classifies a valid frame by its alive `counter`; returns the class and
    /// the frames this step reports lost.
    pub(crate) fn step(&mut self, counter: u8, rules: Rules) -> (Classification, u8) {
        let Some(last) = self.last else {
            *self = Self {
                last: Some(counter),
                ..Self::new()
            };
            return (Classification::Initial, 0);
        };
        let d = delta(last, counter);
        if d == 0 {
            return (Classification::Repeated, 0);
        }
        if d <= rules.window {
            return (self.advance(counter, d), d - 1);
        }
        match self.stray.map(|s| delta(s, counter)) {
            // The tolerated frame started a new sequence and this one
            // continues it: re-synchronise from here.
            Some(e) if (1..=rules.window).contains(&e) => {
                self.untrusted = rules.resync_frames;
                (self.advance(counter, e), e - 1)
            }
            // Isolated: the reference stays, so that a single stray frame
            // costs no genuine one.
            _ if self.since_stray >= rules.stray_interval => {
                self.stray = Some(counter);
                self.since_stray = 0;
                (Classification::WrongSequence, 0)
            }
            // Strays in a burst (e.g. a second sender on this ID): this one
            // becomes the reference and must re-synchronise.
            _ => {
                *self = Self {
                    last: Some(counter),
                    untrusted: rules.resync_frames,
                    stray: None,
                    since_stray: 0,
                };
                (Classification::WrongSequence, 0)
            }
        }
    }

    /// Moves the reference to `counter`, `d` (1..=window) ahead.
    fn advance(&mut self, counter: u8, d: u8) -> Classification {
        self.last = Some(counter);
        self.stray = None;
        self.since_stray = self.since_stray.saturating_add(1);
        if self.untrusted > 0 {
            self.untrusted -= 1;
            Classification::Resync
        } else if d == 1 {
            Classification::Ok
        } else {
            Classification::OkSomeLost { lost: d - 1 }
        }
    }
}
