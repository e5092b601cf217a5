//! The e-stops an end has received: the newest per source, and which of a
//! poll's e-stops it reports.

use ehs_protocol::{EStop, EStopSource};

use crate::Stamped;

/// The newest e-stop frame (valid CRC, any sequence state) of each source an
/// end receives: every source but its own, so three.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct EStops([Option<Stamped<EStop>>; 3]);

impl EStops {
    /// Keeps `e` as the newest of its source.
    pub(crate) fn record(&mut self, e: Stamped<EStop>) {
        let slots = &mut self.0;
        let source = e.value.source;
        let index = slots
            .iter()
            .position(|s| s.is_some_and(|s| s.value.source == source))
            .or_else(|| slots.iter().position(Option::is_none));
        if let Some(i) = index {
            slots[i] = Some(e);
        }
    }

    /// The newest e-stop from `source`.
    pub(crate) fn newest(&self, source: EStopSource) -> Option<Stamped<EStop>> {
        self.0
            .iter()
            .flatten()
            .find(|e| e.value.source == source)
            .copied()
    }
}

/// The e-stop a poll reports after `seen` and then `next`: an engaged one
/// wins over a release; among equals the later one.
pub(crate) fn merge(seen: Option<EStop>, next: EStop) -> Option<EStop> {
    match seen {
        Some(first) if first.engaged => Some(first),
        _ => Some(next),
    }
}
