//! The alive-counter rules of one stream: AUTOSAR E2E Profile 2's
//! `MaxDeltaCounter` window, with a tolerant reaction to a frame outside it.
//! See `docs/protocol.md` ("Receiver").

use crate::receiver::Classification;

/// The sequence state of one stream. `Copy`, three bytes of state, no heap.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Sequence {
    /// Counter of the last frame that advanced the sequence; `None` before
    /// the first valid frame.
    last: Option<u8>,
    /// In-window frames still needed before the stream is trusted again
    /// (after a confirmed jump); 0 = trusted.
    untrusted: u8,
    /// Counter of the last frame outside the window of `last`: the start of
    /// a new sequence if the next frame continues it, a stray otherwise.
    stray: Option<u8>,
}

/// Alive-counter step from `from` to `to`, modulo 16.
const fn delta(from: u8, to: u8) -> u8 {
    to.wrapping_sub(from) & 0x0F
}

impl Sequence {
    /// Classifies a valid frame by its alive `counter`; returns the class and
    /// the frames this step reports lost. `window` is `max_delta_counter`,
    /// `resync_frames` the frames a confirmed jump must be followed by.
    pub(crate) fn step(
        &mut self,
        counter: u8,
        window: u8,
        resync_frames: u8,
    ) -> (Classification, u8) {
        let Some(last) = self.last else {
            *self = Self {
                last: Some(counter),
                ..Self::default()
            };
            return (Classification::Initial, 0);
        };
        let d = delta(last, counter);
        if d == 0 {
            return (Classification::Repeated, 0);
        }
        if d <= window {
            return (self.advance(counter, d), d - 1);
        }
        match self.stray.map(|s| delta(s, counter)) {
            // The previous out-of-window frame started a new sequence and
            // this one continues it: re-synchronise from here.
            Some(e) if (1..=window).contains(&e) => {
                self.untrusted = resync_frames;
                (self.advance(counter, e), e - 1)
            }
            // Out of window: not usable, and the reference stays, so that a
            // single stray frame costs no genuine one.
            _ => {
                self.stray = Some(counter);
                (Classification::WrongSequence, 0)
            }
        }
    }

    /// Moves the reference to `counter`, `d` (1..=window) ahead.
    fn advance(&mut self, counter: u8, d: u8) -> Classification {
        self.last = Some(counter);
        self.stray = None;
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
