//! Requests on the I/O thread: lines taken from a connection's input, each answered at
//! once (an e-stop, a refusal, a bad line) or queued for the connection's worker. A
//! request for the handler needs one of its uid's turns ([`SocketLimits`]): with all taken,
//! it waits for the next, behind those of the uid's other connections that waited
//! first, so that no flood of one uid refuses its newest request.
//!
//! [`SocketLimits`]: super::SocketLimits

use std::time::Duration;

use crate::server::clock::Moment;

use tracing::warn;

use super::{EventLoop, Handler};
use crate::server::audit;
use crate::server::connection::{InFlight, Job, Line, Phase, Stream};
use crate::server::worker::{self, Worker};
use crate::{Request, RequestError, Response};

/// The answer when the handler panicked.
const INTERNAL_ERROR: &str = "internal error in ehsd (see its log); closing";

impl<H: Handler + Sync> EventLoop<'_, '_, '_, H> {
    /// Runs the complete lines of connection `id` while it may take more.
    pub(super) fn take_lines(&mut self, id: u64, now: Moment) {
        loop {
            let Some(conn) = self.conns.get_mut(&id) else {
                return;
            };
            let takes = match conn.phase {
                Phase::Requests => !conn.stream_requested && conn.takes_requests(),
                Phase::Refused(_) => true,
                Phase::Streaming(_) | Phase::Closing => false,
            };
            if !takes || conn.gone {
                return;
            }
            let Some(line) = conn.next_line() else {
                return;
            };
            let request = match line {
                Line::Complete(bytes) => Request::from_line(&bytes),
                Line::TooLong => Err(RequestError::TooLong),
            };
            if matches!(conn.phase, Phase::Refused(_)) {
                self.refused_request(id, request, now);
            } else {
                self.request(id, request, now);
            }
        }
    }

    /// The one request of a connection over a limit: an `estop` runs, nothing else.
    fn refused_request(&mut self, id: u64, request: Result<Request, RequestError>, now: Moment) {
        let answer = match request {
            Ok(Request::Estop) => self.estop(id),
            _ => match &self.conns[&id].phase {
                Phase::Refused(reason) => Response::error(reason.clone()),
                _ => return,
            },
        };
        if let Some(conn) = self.conns.get_mut(&id) {
            conn.jobs.push_back(Job::Last(answer));
        }
        self.advance(id, now);
    }

    /// Queues (or, for `estop`, runs) one request of a served connection.
    fn request(&mut self, id: u64, request: Result<Request, RequestError>, now: Moment) {
        let job = match request {
            Err(e) => {
                let uid = self.conns[&id].peer.uid;
                warn!("control socket: rejected a request from uid {uid}: {e}");
                Job::Last(Response::error(e.to_string()))
            }
            Ok(Request::Estop) => Job::Answered(self.estop(id)),
            Ok(request) => {
                let Some(conn) = self.conns.get_mut(&id) else {
                    return;
                };
                if request.needs_operator() && !conn.operator {
                    audit::not_an_operator(&conn.peer, &request);
                    Job::Answered(Response::error(format!(
                        "{} is for operators ({}); uid {} is not one",
                        request.cmd(),
                        self.setup.access.operators(),
                        conn.peer.uid
                    )))
                } else if let Some(rate_hz) = request.telemetry_rate_hz() {
                    conn.stream_requested = true;
                    Job::Stream(rate_hz, request.telemetry_joint().map(str::to_owned))
                } else {
                    if request.needs_operator() {
                        audit::forwarded(&conn.peer, &request);
                    }
                    Job::Call(request)
                }
            }
        };
        if let Some(conn) = self.conns.get_mut(&id) {
            conn.jobs.push_back(job);
        }
        self.advance(id, now);
    }

    /// Runs an e-stop from connection `id` at once (before anything queued) and logs it.
    fn estop(&mut self, id: u64) -> Response {
        let answer = worker::call(self.handler, Request::Estop)
            .unwrap_or_else(|| Response::error(INTERNAL_ERROR));
        audit::answered(&self.conns[&id].peer, "estop", &answer);
        answer
    }

    /// Works through connection `id`'s queue until a request is with its worker or
    /// waits for a turn.
    pub(super) fn advance(&mut self, id: u64, now: Moment) {
        let Some(conn) = self.conns.get_mut(&id) else {
            return;
        };
        while conn.in_flight.is_none() {
            let Some(job) = conn.jobs.pop_front() else {
                break;
            };
            match job {
                Job::Answered(answer) => {
                    conn.send_line(&answer, now);
                    conn.idle_since = now;
                }
                Job::Last(answer) => {
                    conn.send_line(&answer, now);
                    conn.jobs.clear();
                    conn.phase = Phase::Closing;
                }
                Job::Stream(rate_hz, joint) => {
                    match self.admission.open_stream(conn.peer.uid).and_then(|()| {
                        super::sample(self.handler, joint.as_deref())
                            .map(drop)
                            .inspect_err(|_| self.admission.close_stream(conn.peer.uid))
                    }) {
                        Ok(()) => {
                            conn.send_line(&Response::Telemetry { rate_hz }, now);
                            conn.phase = Phase::Streaming(Stream {
                                period: Duration::from_secs(1) / rate_hz.max(1),
                                next: now,
                                joint,
                            });
                        }
                        Err(reason) => {
                            conn.send_line(&Response::error(reason), now);
                            conn.phase = Phase::Closing;
                        }
                    }
                }
                Job::Call(request) => {
                    let uid = conn.peer.uid;
                    let limits = &self.setup.limits;
                    if !conn.turn_granted && !self.admission.take_turn(uid, id, limits) {
                        conn.waiting = true;
                        conn.jobs.push_front(Job::Call(request));
                        break;
                    }
                    conn.turn_granted = false;
                    conn.waiting = false;
                    let flight = InFlight {
                        cmd: request.cmd(),
                        audited: request.needs_operator(),
                    };
                    if conn.worker.is_none() {
                        let done = self.done_tx.clone();
                        let wake = self.wake.clone();
                        match Worker::spawn(self.scope, self.handler, id, done, wake) {
                            Ok(worker) => conn.worker = Some(worker),
                            Err(e) => warn!("control socket: cannot start a worker: {e}"),
                        }
                    }
                    if conn.worker.as_ref().is_some_and(|w| w.call(request)) {
                        conn.in_flight = Some(flight);
                    } else {
                        conn.send_line(&Response::error(INTERNAL_ERROR), now);
                        conn.jobs.clear();
                        conn.phase = Phase::Closing;
                        self.handoffs.push(uid);
                    }
                }
            }
        }
    }

    /// Takes the workers' answers and sends them in their turn; the turns they held
    /// pass on.
    pub(super) fn collect_answers(&mut self, now: Moment) {
        while let Ok((id, answer)) = self.done_rx.try_recv() {
            let Some(conn) = self.conns.get_mut(&id) else {
                if let Some(uid) = self.orphans.remove(&id) {
                    self.handoffs.push(uid);
                }
                continue;
            };
            let flight = conn.in_flight.take();
            if flight.is_some() {
                self.handoffs.push(conn.peer.uid);
            }
            let job = match answer {
                Some(answer) => {
                    if let Some(InFlight { cmd, audited: true }) = flight {
                        audit::answered(&conn.peer, cmd, &answer);
                    }
                    Job::Answered(answer)
                }
                None => Job::Last(Response::error(INTERNAL_ERROR)),
            };
            conn.jobs.push_front(job);
            // Its next request, if any, queues behind those already waiting.
            self.advance(id, now);
            self.take_lines(id, now);
        }
        self.hand_on_turns(now);
    }

    /// Passes each ended turn to the connection of its uid that has waited longest.
    pub(super) fn hand_on_turns(&mut self, now: Moment) {
        while let Some(uid) = self.handoffs.pop() {
            let Some(next) = self.admission.end_turn(uid) else {
                continue;
            };
            let Some(conn) = self.conns.get_mut(&next) else {
                self.handoffs.push(uid);
                continue;
            };
            conn.turn_granted = true;
            conn.waiting = false;
            self.advance(next, now);
            self.take_lines(next, now);
            if let Some(conn) = self.conns.get_mut(&next)
                && conn.turn_granted
            {
                // Its request was answered otherwise: the turn goes on.
                conn.turn_granted = false;
                self.handoffs.push(uid);
            }
        }
    }
}
