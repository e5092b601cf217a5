//! How much of the server one client may hold: the connections open (all uids
//! together, shared fairly between uids when full), the turns of each uid's requests
//! with the handler, and the telemetry streams.

use std::collections::{HashMap, VecDeque};
use std::time::Duration;

/// How long a client may take to send its next complete request (from connecting or
/// from its previous answer), and to take an answer; the default idle timeout.
pub const CLIENT_TIMEOUT: Duration = Duration::from_secs(2);
/// Requests of one uid with the handler at once, by default.
pub const DEFAULT_CONNECTIONS_PER_UID: usize = 8;
/// Connections open at once, all uids together. When full, a new connection makes room
/// by closing one of the uid holding the most (see [`QUIET_GRACE`]).
pub const MAX_CONNECTIONS: usize = 128;
/// A connection quiet for less than this (since it connected, or since its last
/// answer) is never closed to make room: a client between its `connect` and its
/// request, or between two requests, keeps its connection.
pub const QUIET_GRACE: Duration = Duration::from_millis(100);
/// Telemetry streams one uid may have open at once.
pub const MAX_TELEMETRY_STREAMS_PER_UID: usize = 4;
/// Telemetry streams open at once, all uids together.
pub const MAX_TELEMETRY_STREAMS: usize = 16;
/// Connections over [`MAX_CONNECTIONS`] kept at once, each for at most
/// [`ESTOP_GRACE`], to run an `estop` they send; a new one beyond this makes room by
/// closing the oldest (after reading what it sent).
pub(crate) const MAX_REFUSED: usize = 32;
/// How long a connection over [`MAX_CONNECTIONS`] may take to send an `estop`.
pub const ESTOP_GRACE: Duration = Duration::from_millis(100);

/// The server's per-client limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SocketLimits {
    /// Requests of one uid with the handler at once (at least 1): the requests of its
    /// other connections wait their turn, in the order they were read. (The name is
    /// the configuration key's, `[daemon] socket_connections_per_uid`; connections
    /// themselves are bounded by [`MAX_CONNECTIONS`], shared fairly between uids.)
    pub connections_per_uid: usize,
    /// How long a connection may stay without a complete request, or without taking
    /// its answer, before it is closed (at least 1 ms). Telemetry streams are exempt
    /// while they take their samples.
    pub idle_timeout: Duration,
}

impl Default for SocketLimits {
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
    /// Served (it counts towards [`MAX_CONNECTIONS`] until it closes).
    Served,
    /// Over [`MAX_CONNECTIONS`]: it may still send an `estop` within [`ESTOP_GRACE`];
    /// the reason.
    Refused(String),
}

/// One uid's turns with the handler.
#[derive(Debug, Default)]
struct Turns {
    /// Requests with the handler (or granted a turn and about to be).
    running: usize,
    /// Connections whose next request waits for a turn, first come first.
    waiting: VecDeque<u64>,
}

/// Counts of open connections, turns and streams, by uid.
#[derive(Debug, Default)]
pub(crate) struct Admission {
    per_uid: HashMap<u32, usize>,
    turns: HashMap<u32, Turns>,
    streams: HashMap<u32, usize>,
    served: usize,
    refused: usize,
    streaming: usize,
}

impl Admission {
    /// True while [`MAX_CONNECTIONS`] are open: a new one needs room first.
    pub(crate) fn full(&self) -> bool {
        self.served >= MAX_CONNECTIONS
    }

    /// The uid a new connection of `uid` takes room from: the one holding the most
    /// connections, `uid` itself when it holds as many. A flood of one uid thus only
    /// ever closes its own connections, and any other uid still gets in.
    pub(crate) fn heaviest(&self, uid: u32) -> u32 {
        let own = self.open(uid);
        self.per_uid
            .iter()
            .filter(|&(_, &n)| n > own)
            .max_by_key(|&(&other, &n)| (n, std::cmp::Reverse(other)))
            .map_or(uid, |(&other, _)| other)
    }

    /// Connections `uid` holds open.
    pub(crate) fn open(&self, uid: u32) -> usize {
        self.per_uid.get(&uid).copied().unwrap_or(0)
    }

    /// Decides for a new connection of `uid` and counts it.
    pub(crate) fn admit(&mut self, uid: u32) -> Admit {
        if self.full() {
            self.refused += 1;
            return Admit::Refused(format!(
                "ehsd is busy: {MAX_CONNECTIONS} control connections open, none of them \
                 quiet for {} ms; try again",
                QUIET_GRACE.as_millis()
            ));
        }
        *self.per_uid.entry(uid).or_insert(0) += 1;
        self.served += 1;
        Admit::Served
    }

    /// True while more connections over the limit are kept than [`MAX_REFUSED`].
    pub(crate) fn too_many_refused(&self) -> bool {
        self.refused > MAX_REFUSED
    }

    /// A connection that [`Admission::admit`] counted has closed.
    pub(crate) fn release(&mut self, uid: u32, admitted: &Admit) {
        match admitted {
            Admit::Served => {
                decrement(&mut self.per_uid, uid);
                self.served -= 1;
            }
            Admit::Refused(_) => self.refused -= 1,
        }
    }

    /// Takes a turn with the handler for connection `id` of `uid`, or queues it for
    /// the next free one (false: [`Admission::end_turn`] hands it over later).
    pub(crate) fn take_turn(&mut self, uid: u32, id: u64, limits: &SocketLimits) -> bool {
        let turns = self.turns.entry(uid).or_default();
        if turns.running < limits.connections_per_uid.max(1) && turns.waiting.is_empty() {
            turns.running += 1;
            return true;
        }
        if !turns.waiting.contains(&id) {
            turns.waiting.push_back(id);
        }
        false
    }

    /// A turn of `uid` is over: it passes to the connection that has waited longest,
    /// returned (its request goes to the handler now), or is given back.
    pub(crate) fn end_turn(&mut self, uid: u32) -> Option<u64> {
        let turns = self.turns.get_mut(&uid)?;
        if let Some(next) = turns.waiting.pop_front() {
            return Some(next);
        }
        turns.running = turns.running.saturating_sub(1);
        if turns.running == 0 {
            self.turns.remove(&uid);
        }
        None
    }

    /// Connection `id` of `uid` closed while waiting for a turn.
    pub(crate) fn forget_waiting(&mut self, uid: u32, id: u64) {
        if let Some(turns) = self.turns.get_mut(&uid) {
            turns.waiting.retain(|&w| w != id);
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

    fn limits(per_uid: usize) -> SocketLimits {
        SocketLimits {
            connections_per_uid: per_uid,
            ..SocketLimits::default()
        }
    }

    #[test]
    fn connections_are_capped_in_total_and_any_uid_may_open_them() {
        let mut admission = Admission::default();
        for _ in 0..MAX_CONNECTIONS - 1 {
            assert_eq!(admission.admit(1000), Admit::Served);
        }
        assert_eq!(admission.admit(1001), Admit::Served, "another uid");
        assert!(admission.full());
        let refused = admission.admit(1001);
        assert_eq!(
            refused,
            Admit::Refused(format!(
                "ehsd is busy: {MAX_CONNECTIONS} control connections open, none of them quiet \
                 for 100 ms; try again"
            ))
        );
        admission.release(1001, &refused);
        admission.release(1000, &Admit::Served);
        assert!(!admission.full());
        assert_eq!(admission.admit(1001), Admit::Served, "room back");
    }

    #[test]
    fn room_is_taken_from_the_uid_holding_the_most() {
        let mut admission = Admission::default();
        for _ in 0..100 {
            admission.admit(1001);
        }
        for _ in 0..3 {
            admission.admit(1000);
        }
        // Another uid's flood never takes room from this one, this one takes it from
        // the flood, and the flooder takes it from itself.
        assert_eq!(admission.heaviest(1000), 1001);
        assert_eq!(admission.heaviest(1001), 1001);
        assert_eq!(admission.heaviest(7), 1001, "a uid with none open");
        let mut even = Admission::default();
        even.admit(5);
        even.admit(6);
        assert_eq!(even.heaviest(5), 5, "a tie: its own");
        assert_eq!(even.heaviest(6), 6);
    }

    #[test]
    fn refusals_past_their_cap_are_flagged() {
        let mut admission = Admission::default();
        for _ in 0..MAX_CONNECTIONS {
            admission.admit(7);
        }
        for _ in 0..MAX_REFUSED {
            assert!(matches!(admission.admit(7), Admit::Refused(_)));
        }
        assert!(!admission.too_many_refused());
        let one_more = admission.admit(7);
        assert!(admission.too_many_refused());
        admission.release(7, &one_more);
        assert!(!admission.too_many_refused());
    }

    #[test]
    fn turns_pass_in_the_order_requests_waited_and_never_between_uids() {
        let limits = limits(2);
        let mut admission = Admission::default();
        assert!(admission.take_turn(1000, 1, &limits));
        assert!(admission.take_turn(1000, 2, &limits));
        assert!(!admission.take_turn(1000, 3, &limits), "both turns taken");
        assert!(!admission.take_turn(1000, 4, &limits));
        assert!(!admission.take_turn(1000, 3, &limits), "queued once");
        assert!(admission.take_turn(1001, 9, &limits), "another uid's turns");
        assert_eq!(admission.end_turn(1000), Some(3));
        // A connection answered just now queues behind those waiting.
        assert!(!admission.take_turn(1000, 1, &limits));
        admission.forget_waiting(1000, 4);
        assert_eq!(admission.end_turn(1000), Some(1));
        assert_eq!(admission.end_turn(1000), None);
        assert_eq!(admission.end_turn(1000), None);
        assert!(admission.take_turn(1000, 5, &limits));
        assert!(admission.take_turn(1000, 6, &limits));
        assert!(!admission.take_turn(1000, 7, &limits));
        assert_eq!(admission.end_turn(1001), None);
        assert!(admission.take_turn(1001, 9, &limits));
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
