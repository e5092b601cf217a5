//! The audit trail: every operator command accepted or refused, every e-stop (those of
//! the e-stop socket at most one line a second, with a count) and refused connections
//! (likewise), with the peer's uid and pid (tracing target `audit`, each message
//! starting `audit: ` for logs that do not show targets).

use std::time::Duration;

use crate::server::clock::Moment;

use tracing::{info, warn};

use super::access::Peer;
use crate::{Request, Response};

/// Refused connections, and e-stops of the e-stop socket, are logged at most this often
/// (a flood would fill the log).
const REFUSAL_LOG_INTERVAL: Duration = Duration::from_secs(1);

/// An operator command (or an e-stop) the handler answered.
pub(crate) fn answered(peer: &Peer, cmd: &str, response: &Response) {
    let Peer { uid, pid, .. } = *peer;
    match response {
        Response::Error(error) => {
            warn!(target: "audit", uid, pid, cmd, "audit: refused by ehsd: {error}");
        }
        Response::Done {
            message: Some(message),
        } => info!(target: "audit", uid, pid, cmd, "audit: accepted: {message}"),
        _ => info!(target: "audit", uid, pid, cmd, "audit: accepted"),
    }
}

/// An operator command from a peer that is no operator.
pub(crate) fn not_an_operator(peer: &Peer, request: &Request) {
    let Peer { uid, pid, .. } = *peer;
    let cmd = request.cmd();
    warn!(target: "audit", uid, pid, cmd, "audit: refused: not an operator");
}

/// An operator command handed to the handler, before its answer (an upload's size).
pub(crate) fn forwarded(peer: &Peer, request: &Request) {
    let Peer { uid, pid, .. } = *peer;
    let cmd = request.cmd();
    if let Request::UploadTrajectory { name, csv, .. } = request {
        let bytes = csv.len();
        info!(target: "audit", uid, pid, cmd, bytes, "audit: trajectory upload {name:?} received");
    }
}

/// Logs refused connections, at most once per [`REFUSAL_LOG_INTERVAL`] with the count
/// of those not logged.
#[derive(Debug, Default)]
pub(crate) struct Refusals {
    last: Option<Moment>,
    unlogged: u64,
}

impl Refusals {
    /// A connection of `peer` refused at `now` for `reason`.
    pub(crate) fn refused(&mut self, peer: &Peer, reason: &str, now: Moment) {
        if self
            .last
            .is_some_and(|last| now.duration_since(last) < REFUSAL_LOG_INTERVAL)
        {
            self.unlogged += 1;
            return;
        }
        let Peer { uid, pid, .. } = *peer;
        let also = std::mem::take(&mut self.unlogged);
        warn!(target: "audit", uid, pid, also_refused = also, "audit: connection refused: {reason}");
        self.last = Some(now);
    }
}

/// Logs the e-stops of the e-stop socket: each one, except that within
/// [`REFUSAL_LOG_INTERVAL`] of a logged one they are counted and the count goes with
/// the next line logged (a flood of datagrams would fill the log).
#[derive(Debug, Default)]
pub(crate) struct Estops {
    last: Option<Moment>,
    unlogged: u64,
}

impl Estops {
    /// An e-stop from `peer` (None: a sender without credentials) answered at `now`.
    pub(crate) fn answered(&mut self, peer: Option<&Peer>, response: &Response, now: Moment) {
        if self
            .last
            .is_some_and(|last| now.duration_since(last) < REFUSAL_LOG_INTERVAL)
        {
            self.unlogged += 1;
            return;
        }
        self.last = Some(now);
        let also = std::mem::take(&mut self.unlogged);
        let (uid, pid) = peer.map_or((None, None), |p| (Some(p.uid), Some(p.pid)));
        let cmd = "estop";
        match response {
            Response::Error(error) => {
                warn!(target: "audit", uid, pid, cmd, also, "audit: e-stop socket: refused by ehsd: {error}");
            }
            Response::Done {
                message: Some(message),
            } => {
                info!(target: "audit", uid, pid, cmd, also, "audit: e-stop socket: accepted: {message}")
            }
            _ => info!(target: "audit", uid, pid, cmd, also, "audit: e-stop socket: accepted"),
        }
    }
}
