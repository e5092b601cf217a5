//! How much of the server one client may hold, and the admission of new connections.

use std::collections::HashMap;
use std::time::Duration;

/// How long a client may take to send its next complete request (from connecting or
/// from its previous answer), and to take an answer; the default idle timeout.
pub const CLIENT_TIMEOUT: Duration = Duration::from_secs(2);
/// Connections one uid may have open at once, by default.
pub const DEFAULT_CONNECTIONS_PER_UID: usize = 8;
/// Connections open at once, all uids together.
pub const MAX_CONNECTIONS: usize = 128;
/// Telemetry streams one uid may have open at once.
pub const MAX_TELEMETRY_STREAMS_PER_UID: usize = 4;
/// Telemetry streams open at once, all uids together.
pub const MAX_TELEMETRY_STREAMS: usize = 16;
/// Connections over a limit kept at once, each for at most [`ESTOP_GRACE`], to run an
/// `estop` they send; a new one beyond this makes room by closing the oldest.
pub(crate) const MAX_REFUSED: usize = 32;
/// How long a connection over a limit may take to send an `estop`.
pub const ESTOP_GRACE: Duration = Duration::from_millis(100);

/// The server's per-client limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Connections one uid may have open at once (at least 1).
    pub connections_per_uid: usize,
    /// How long a connection may stay without a complete request, or without taking
    /// its answer, before it is closed (at least 1 ms). Telemetry streams are exempt
    /// while they take their samples.
    pub idle_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            connections_per_uid: DEFAULT_CONNECTIONS_PER_UID,
            idle_timeout: CLIENT_TIMEOUT,
        }
    }
}

/// What becomes of a new connection.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Admit {
    /// Served (it holds one of its uid's slots until it closes).
    Served,
    /// Over a limit: it may still send an `estop` within [`ESTOP_GRACE`]; the reason.
    Refused(String),
}

/// Counts of open connections and streams, by uid.
#[derive(Debug, Default)]
pub(crate) struct Admission {
    per_uid: HashMap<u32, usize>,
    streams: HashMap<u32, usize>,
    served: usize,
    refused: usize,
    streaming: usize,
}

impl Admission {
    /// Decides for a new connection of `uid` and counts it.
    pub(crate) fn admit(&mut self, uid: u32, limits: &Limits) -> Admit {
        let open = self.per_uid.get(&uid).copied().unwrap_or(0);
        let reason = if open >= limits.connections_per_uid.max(1) {
            format!(
                "ehsd is busy: uid {uid} has {open} control connections open, its limit; \
                 close some and try again"
            )
        } else if self.served >= MAX_CONNECTIONS {
            format!("ehsd is busy: {MAX_CONNECTIONS} control connections open; try again")
        } else {
            *self.per_uid.entry(uid).or_insert(0) += 1;
            self.served += 1;
            return Admit::Served;
        };
        self.refused += 1;
        Admit::Refused(reason)
    }

    /// Whether `uid` holds all the connections its limit allows.
    pub(crate) fn at_limit(&self, uid: u32, limits: &Limits) -> bool {
        self.per_uid.get(&uid).copied().unwrap_or(0) >= limits.connections_per_uid.max(1)
    }

    /// True while more connections over a limit are kept than [`MAX_REFUSED`].
    pub(crate) fn too_many_refused(&self) -> bool {
        self.refused > MAX_REFUSED
    }

    /// A connection that [`Admit`] counted has closed.
    pub(crate) fn release(&mut self, uid: u32, admitted: &Admit) {
        match admitted {
            Admit::Served => {
                decrement(&mut self.per_uid, uid);
                self.served -= 1;
            }
            Admit::Refused(_) => self.refused -= 1,
        }
    }

    /// Takes a telemetry stream slot for `uid`, or says why not.
    pub(crate) fn open_stream(&mut self, uid: u32) -> Result<(), String> {
        let open = self.streams.get(&uid).copied().unwrap_or(0);
        if open >= MAX_TELEMETRY_STREAMS_PER_UID {
            return Err(format!(
                "too many telemetry streams (uid {uid} has {open} open); try again later"
            ));
        }
        if self.streaming >= MAX_TELEMETRY_STREAMS {
            return Err(format!(
                "too many telemetry streams ({MAX_TELEMETRY_STREAMS} open); try again later"
            ));
        }
        *self.streams.entry(uid).or_insert(0) += 1;
        self.streaming += 1;
        Ok(())
    }

    /// Gives a stream slot of `uid` back.
    pub(crate) fn close_stream(&mut self, uid: u32) {
        decrement(&mut self.streams, uid);
        self.streaming -= 1;
    }
}

fn decrement(counts: &mut HashMap<u32, usize>, uid: u32) {
    if let Some(n) = counts.get_mut(&uid) {
        *n -= 1;
        if *n == 0 {
            counts.remove(&uid);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_uid_at_its_limit_leaves_the_others_served() {
        let limits = Limits {
            connections_per_uid: 2,
            ..Limits::default()
        };
        let mut admission = Admission::default();
        assert_eq!(admission.admit(1000, &limits), Admit::Served);
        assert_eq!(admission.admit(1000, &limits), Admit::Served);
        let refused = admission.admit(1000, &limits);
        assert_eq!(
            refused,
            Admit::Refused(
                "ehsd is busy: uid 1000 has 2 control connections open, its limit; close some and try again"
                    .into()
            )
        );
        assert_eq!(admission.admit(1001, &limits), Admit::Served, "another uid");
        admission.release(1000, &refused);
        admission.release(1000, &Admit::Served);
        assert_eq!(admission.admit(1000, &limits), Admit::Served, "slot back");
    }

    #[test]
    fn refusals_past_their_cap_are_flagged() {
        let limits = Limits {
            connections_per_uid: 1,
            ..Limits::default()
        };
        let mut admission = Admission::default();
        assert_eq!(admission.admit(7, &limits), Admit::Served);
        for _ in 0..MAX_REFUSED {
            assert!(matches!(admission.admit(7, &limits), Admit::Refused(_)));
        }
        assert!(!admission.too_many_refused());
        let one_more = admission.admit(7, &limits);
        assert!(admission.too_many_refused());
        admission.release(7, &one_more);
        assert!(!admission.too_many_refused());
    }

    #[test]
    fn the_total_is_capped_across_uids() {
        let limits = Limits::default();
        let mut admission = Admission::default();
        for uid in 0..MAX_CONNECTIONS {
            let uid = u32::try_from(uid).unwrap();
            assert_eq!(admission.admit(uid, &limits), Admit::Served);
        }
        assert_eq!(
            admission.admit(99_999, &limits),
            Admit::Refused(format!(
                "ehsd is busy: {MAX_CONNECTIONS} control connections open; try again"
            ))
        );
    }

    #[test]
    fn streams_are_capped_per_uid_and_in_total() {
        let mut admission = Admission::default();
        for _ in 0..MAX_TELEMETRY_STREAMS_PER_UID {
            admission.open_stream(5).unwrap();
        }
        assert_eq!(
            admission.open_stream(5).unwrap_err(),
            "too many telemetry streams (uid 5 has 4 open); try again later"
        );
        admission.close_stream(5);
        admission.open_stream(5).unwrap();
        let mut uid = 100;
        while admission.streaming < MAX_TELEMETRY_STREAMS {
            admission.open_stream(uid).unwrap();
            uid += 1;
        }
        assert!(admission.open_stream(uid).unwrap_err().contains("16 open"));
    }
}
