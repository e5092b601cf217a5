//! One client connection on the I/O thread: its nonblocking socket, its input and
//! output buffers, its queue of requests and what it is doing.

use std::collections::VecDeque;
use std::io::{self, Read};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::time::Duration;

use crate::server::clock::Moment;

use nix::errno::Errno;
use nix::sys::socket::{MsgFlags, send};
use serde::Serialize;
use tracing::error;

use super::access::Peer;
use super::limits::{Admit, ESTOP_GRACE};
use super::worker::Worker;
use crate::{Request, Response, SCHEMA_VERSION};

/// Bytes read from one connection per turn of the loop, so that none starves the rest.
const READ_BUDGET: usize = 64 << 10;
/// Requests queued on one connection; beyond this it is not read until they are done.
const MAX_QUEUED: usize = 8;
/// Output a telemetry stream may have waiting; a sample beyond it is skipped.
pub(crate) const STREAM_BACKLOG: usize = 64 << 10;

/// What a connection is doing.
#[derive(Debug)]
pub(crate) enum Phase {
    /// Reading requests and answering them in order.
    Requests,
    /// Over a limit: an `estop` sent before the deadline is run, anything else gets
    /// the reason.
    Refused(String),
    /// Streaming telemetry: input is discarded.
    Streaming(Stream),
    /// Answered for the last time: closed once the output is sent.
    Closing,
}

/// A telemetry stream's schedule.
#[derive(Debug)]
pub(crate) struct Stream {
    /// Time between samples.
    pub(crate) period: Duration,
    /// When the next sample is due.
    pub(crate) next: Moment,
    /// The joint streamed (`None`: not named).
    pub(crate) joint: Option<String>,
}

/// A request waiting its turn on its connection.
#[derive(Debug)]
pub(crate) enum Job {
    /// For the handler, on the connection's worker.
    Call(Request),
    /// Already answered (an e-stop, a refusal): sent in its turn.
    Answered(Response),
    /// The last answer: sent in its turn, then the connection closes.
    Last(Response),
    /// Start streaming at this rate, Hz, the samples of this joint (`None`: not named).
    Stream(u32, Option<String>),
}

/// A request with a connection's worker.
#[derive(Debug)]
pub(crate) struct InFlight {
    /// Its `cmd`.
    pub(crate) cmd: &'static str,
    /// Whether its answer goes in the audit trail (an operator command).
    pub(crate) audited: bool,
}

/// A line taken from the input.
pub(crate) enum Line {
    /// A complete line, without its newline.
    Complete(Vec<u8>),
    /// The line grew past the connection's limit.
    TooLong,
}

/// One client connection.
#[derive(Debug)]
pub(crate) struct Conn {
    pub(crate) stream: UnixStream,
    pub(crate) peer: Peer,
    /// How the connection was admitted (what it holds of the limits).
    pub(crate) admitted: Admit,
    pub(crate) operator: bool,
    pub(crate) phase: Phase,
    /// Requests in their turn; the front one may be with the worker.
    pub(crate) jobs: VecDeque<Job>,
    /// The request with the worker, if any.
    pub(crate) in_flight: Option<InFlight>,
    pub(crate) worker: Option<Worker>,
    /// When the connection last had nothing to do (connected or answered); for
    /// [`Phase::Refused`], when it was accepted.
    pub(crate) idle_since: Moment,
    /// When the client's last bytes were read.
    pub(crate) heard_at: Moment,
    /// The client has sent all it will (end of input).
    pub(crate) eof: bool,
    /// The client has gone (hang-up or error): nothing more can be sent.
    pub(crate) gone: bool,
    /// A telemetry request was read: later lines are ignored.
    pub(crate) stream_requested: bool,
    /// The front request waits for a turn with the handler (its uid has all of its
    /// turns taken).
    pub(crate) waiting: bool,
    /// A turn was handed to this connection: its front request goes to the worker.
    pub(crate) turn_granted: bool,
    input: Vec<u8>,
    max_line: usize,
    output: Vec<u8>,
    /// Since when output has been waiting without the client taking any.
    stalled_since: Option<Moment>,
}

impl Conn {
    /// A connection accepted at `now`, reading lines of at most
    /// [`crate::MAX_REQUEST_BYTES`] bytes.
    pub(crate) fn new(stream: UnixStream, peer: Peer, admitted: Admit, now: Moment) -> Self {
        let phase = match &admitted {
            Admit::Refused(reason) => Phase::Refused(reason.clone()),
            Admit::Served => Phase::Requests,
        };
        Self {
            stream,
            peer,
            admitted,
            operator: false,
            phase,
            jobs: VecDeque::new(),
            in_flight: None,
            worker: None,
            idle_since: now,
            heard_at: now,
            eof: false,
            gone: false,
            stream_requested: false,
            waiting: false,
            turn_granted: false,
            input: Vec::new(),
            max_line: crate::MAX_REQUEST_BYTES,
            output: Vec::new(),
            stalled_since: None,
        }
    }

    /// Lets this connection send lines of up to `max_line` bytes (operators' uploads).
    pub(crate) fn allow_lines_of(&mut self, max_line: usize) {
        self.max_line = max_line;
    }

    /// True while a request is queued or with the worker.
    pub(crate) fn busy(&self) -> bool {
        self.in_flight.is_some() || !self.jobs.is_empty()
    }

    /// True if closing it to make room loses nothing of what the client sent: no
    /// request queued, running or unanswered, not streaming, and nothing heard from it
    /// (connected, answered or a byte received) for `grace`.
    pub(crate) fn evictable(&self, now: Moment, grace: Duration) -> bool {
        matches!(self.phase, Phase::Requests)
            && !self.busy()
            && !self.stream_requested
            && self.output.is_empty()
            && !self.gone
            && now >= self.idle_since.max(self.heard_at) + grace
    }

    /// True while the queue has room for another request.
    pub(crate) fn takes_requests(&self) -> bool {
        self.jobs.len() < MAX_QUEUED
    }

    /// True if the loop should poll for input.
    pub(crate) fn wants_input(&self) -> bool {
        !self.eof
            && !self.gone
            && match self.phase {
                Phase::Requests => self.takes_requests() && !self.stream_requested,
                Phase::Refused(_) | Phase::Streaming(_) => true,
                Phase::Closing => false,
            }
    }

    /// True if output is waiting.
    pub(crate) fn wants_output(&self) -> bool {
        !self.output.is_empty() && !self.gone
    }

    /// How much output is waiting, bytes.
    pub(crate) fn backlog(&self) -> usize {
        self.output.len()
    }

    /// Reads what the client sent, up to the turn's budget (discarded while streaming).
    pub(crate) fn read(&mut self, now: Moment) -> io::Result<()> {
        let mut chunk = [0u8; 16 << 10];
        let mut taken = 0;
        while taken < READ_BUDGET && self.input.len() <= self.max_line {
            match (&self.stream).read(&mut chunk) {
                Ok(0) => {
                    self.eof = true;
                    break;
                }
                Ok(n) => {
                    taken += n;
                    self.heard_at = now;
                    if !matches!(self.phase, Phase::Streaming(_)) {
                        self.input.extend_from_slice(&chunk[..n]);
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// The next line in the input, if one is complete (a final line without a newline
    /// counts at end of input).
    pub(crate) fn next_line(&mut self) -> Option<Line> {
        if let Some(end) = self.input.iter().position(|&b| b == b'\n') {
            if end > self.max_line {
                return Some(Line::TooLong);
            }
            let mut line: Vec<u8> = self.input.drain(..=end).collect();
            line.pop();
            return Some(Line::Complete(line));
        }
        if self.input.len() > self.max_line {
            return Some(Line::TooLong);
        }
        (self.eof && !self.input.is_empty())
            .then(|| Line::Complete(std::mem::take(&mut self.input)))
    }

    /// True once nothing more will come from the input.
    pub(crate) fn input_done(&self) -> bool {
        self.eof && self.input.is_empty()
    }

    /// Queues one JSON line for the client.
    pub(crate) fn send_line(&mut self, value: &impl Serialize, now: Moment) {
        if self.output.is_empty() {
            self.stalled_since = Some(now);
        }
        self.output.extend_from_slice(&encode(value));
    }

    /// Sends what the client will take now; an error means it is gone.
    pub(crate) fn flush(&mut self, now: Moment) -> io::Result<()> {
        let mut sent = 0;
        while sent < self.output.len() {
            let flags = MsgFlags::MSG_NOSIGNAL | MsgFlags::MSG_DONTWAIT;
            match send(self.stream.as_raw_fd(), &self.output[sent..], flags) {
                Ok(0) => return Err(io::ErrorKind::WriteZero.into()),
                Ok(n) => sent += n,
                Err(Errno::EAGAIN) => break,
                Err(Errno::EINTR) => {}
                Err(e) => return Err(e.into()),
            }
        }
        if sent > 0 {
            self.output.drain(..sent);
            self.stalled_since = (!self.output.is_empty()).then_some(now);
        }
        Ok(())
    }

    /// When waiting output has made the client too slow (it took none for `timeout`).
    pub(crate) fn stall_deadline(&self, timeout: Duration) -> Option<Moment> {
        self.stalled_since.map(|since| since + timeout)
    }

    /// Why the server closes this connection now, if its time is up: no complete
    /// request within `timeout`, or a refused connection's e-stop grace over.
    pub(crate) fn closing_reason(&self, now: Moment, timeout: Duration) -> Option<String> {
        match &self.phase {
            Phase::Requests if !self.busy() && now >= self.idle_since + timeout => {
                let secs = timeout.as_secs_f64();
                Some(format!("no complete request within {secs} s; closing"))
            }
            Phase::Refused(reason) if now >= self.idle_since + ESTOP_GRACE => Some(reason.clone()),
            _ => None,
        }
    }
    /// True once the connection can be dropped: gone, or finished and flushed.
    pub(crate) fn finished(&self) -> bool {
        if self.gone {
            return true;
        }
        if !self.output.is_empty() {
            return false;
        }
        match self.phase {
            Phase::Closing => true,
            Phase::Requests => self.input_done() && !self.busy(),
            Phase::Refused(_) | Phase::Streaming(_) => false,
        }
    }
}

/// Serialises `value` as one line. Never fails: the protocol's types always encode.
pub(crate) fn encode(value: &impl Serialize) -> Vec<u8> {
    let mut line = serde_json::to_vec(value).unwrap_or_else(|e| {
        error!("control socket: cannot encode a response: {e}");
        format!(
            r#"{{"ok":false,"schema_version":{SCHEMA_VERSION},"error":"internal error: cannot encode the response"}}"#
        )
        .into_bytes()
    });
    line.push(b'\n');
    line
}
