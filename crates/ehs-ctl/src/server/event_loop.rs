//! The I/O thread: one `poll` over the listener, the wake-up socket and every
//! connection, all nonblocking. Nothing here waits on a client or on the handler:
//! requests go to their connection's worker, except `estop`, which the handler runs
//! right here as soon as its line is read.

use std::collections::BTreeMap;
use std::io;
use std::os::fd::AsFd;
use std::os::unix::net::{UnixListener, UnixStream};
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::Scope;
use std::time::{Duration, Instant};

use nix::errno::Errno;
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use tracing::{debug, error, warn};

use super::access::{Access, Peer};
use super::audit::{self, Refusals};
use super::connection::{Conn, InFlight, Job, Line, Phase, STREAM_BACKLOG, Stream};
use super::limits::{Admission, Admit, ESTOP_GRACE, Limits};
use super::worker::{self, Done, Wake, Wakeup, Worker};
use super::{Clock, Handler};
use crate::{MAX_UPLOAD_BYTES, Request, RequestError, Response, TelemetryLine};

/// Longest wait in `poll`, so that the shutdown flag and an injected clock are seen.
const POLL_SLICE: Duration = Duration::from_millis(100);
/// Connections accepted per turn of the loop.
const ACCEPT_BATCH: usize = 32;
/// Pause after a failed `accept` (e.g. out of file descriptors) before the next try.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);
/// The answer when the handler panicked.
const INTERNAL_ERROR: &str = "internal error in ehsd (see its log); closing";

/// What a `poll` found ready.
#[derive(Debug, Default)]
struct Ready {
    /// A connection is waiting to be accepted.
    listener: bool,
    /// A worker has answered.
    woken: bool,
    /// The connections with events, and their events.
    conns: Vec<(u64, PollFlags)>,
}

/// What the loop is given by [`super::Server::serve`].
pub(crate) struct Setup<'a> {
    pub(crate) listener: &'a UnixListener,
    pub(crate) shutdown: &'a AtomicBool,
    pub(crate) clock: &'a dyn Clock,
    pub(crate) access: &'a Access,
    pub(crate) limits: Limits,
}

/// The loop's state.
pub(crate) struct EventLoop<'a, 'scope, 'env, H> {
    setup: Setup<'a>,
    handler: &'scope H,
    scope: &'scope Scope<'scope, 'env>,
    conns: BTreeMap<u64, Conn>,
    next_id: u64,
    admission: Admission,
    refusals: Refusals,
    wake: Wake,
    wakeup: Wakeup,
    done_tx: Sender<Done>,
    done_rx: Receiver<Done>,
    accept_paused_until: Option<Instant>,
}

impl<'a, 'scope, 'env, H: Handler + Sync> EventLoop<'a, 'scope, 'env, H> {
    /// A loop with no connections yet.
    pub(crate) fn new(
        setup: Setup<'a>,
        handler: &'scope H,
        scope: &'scope Scope<'scope, 'env>,
    ) -> io::Result<Self> {
        let (wake, wakeup) = worker::wake_pair()?;
        let (done_tx, done_rx) = channel();
        Ok(Self {
            setup,
            handler,
            scope,
            conns: BTreeMap::new(),
            next_id: 0,
            admission: Admission::default(),
            refusals: Refusals::default(),
            wake,
            wakeup,
            done_tx,
            done_rx,
            accept_paused_until: None,
        })
    }

    /// Serves until the shutdown flag is raised; an error only if `poll` itself fails.
    pub(crate) fn run(&mut self) -> io::Result<()> {
        while !self.setup.shutdown.load(Ordering::Acquire) {
            self.turn()?;
        }
        Ok(())
    }

    /// One turn: wait for something to do, then do it.
    fn turn(&mut self) -> io::Result<()> {
        let now = self.setup.clock.now();
        let timeout = self.poll_timeout(now);
        let ready = self.poll(now, timeout)?;
        let now = self.setup.clock.now();
        if ready.woken {
            self.wakeup.drain();
        }
        self.collect_answers(now);
        for (id, revents) in ready.conns {
            self.serve_io(id, revents, now);
        }
        if ready.listener {
            self.accept(now);
        }
        self.run_timers(now);
        self.reap();
        Ok(())
    }

    /// Polls the listener, the wake-up socket and every connection.
    fn poll(&self, now: Instant, timeout: Duration) -> io::Result<Ready> {
        let listen = self.accept_paused_until.is_none_or(|t| now >= t);
        let mut fds = Vec::with_capacity(self.conns.len() + 2);
        let listener_events = if listen {
            PollFlags::POLLIN
        } else {
            PollFlags::empty()
        };
        fds.push(PollFd::new(self.setup.listener.as_fd(), listener_events));
        fds.push(PollFd::new(self.wakeup.socket().as_fd(), PollFlags::POLLIN));
        for conn in self.conns.values() {
            let mut events = PollFlags::empty();
            if conn.wants_input() {
                events |= PollFlags::POLLIN;
            }
            if conn.wants_output() {
                events |= PollFlags::POLLOUT;
            }
            fds.push(PollFd::new(conn.stream.as_fd(), events));
        }
        let ms = u16::try_from(timeout.as_micros().div_ceil(1000)).unwrap_or(u16::MAX);
        match poll(&mut fds, PollTimeout::from(ms)) {
            Ok(_) => {}
            Err(Errno::EINTR) => return Ok(Ready::default()),
            Err(e) => return Err(e.into()),
        }
        let revents = |fd: &PollFd<'_>| fd.revents().unwrap_or(PollFlags::empty());
        let conns = self
            .conns
            .keys()
            .zip(&fds[2..])
            .map(|(&id, fd)| (id, revents(fd)))
            .filter(|(_, r)| !r.is_empty())
            .collect();
        Ok(Ready {
            listener: !revents(&fds[0]).is_empty(),
            woken: !revents(&fds[1]).is_empty(),
            conns,
        })
    }

    /// Until the earliest deadline of any connection, at most [`POLL_SLICE`].
    fn poll_timeout(&self, now: Instant) -> Duration {
        let timeout = self.setup.limits.idle_timeout;
        let deadlines = self.conns.values().flat_map(|c| {
            let phase = match &c.phase {
                Phase::Requests if !c.busy() => Some(c.idle_since + timeout),
                Phase::Refused(_) => Some(c.idle_since + ESTOP_GRACE),
                Phase::Streaming(s) => Some(s.next),
                Phase::Requests | Phase::Closing => None,
            };
            phase.into_iter().chain(c.stall_deadline(timeout))
        });
        deadlines
            .chain(self.accept_paused_until)
            .map(|d| d.saturating_duration_since(now))
            .fold(POLL_SLICE, Duration::min)
    }

    /// Accepts what is waiting (a batch per turn).
    fn accept(&mut self, now: Instant) {
        for _ in 0..ACCEPT_BATCH {
            match self.setup.listener.accept() {
                Ok((stream, _)) => self.admit(stream, now),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::Interrupted | io::ErrorKind::ConnectionAborted
                    ) => {}
                Err(e) => {
                    warn!("control socket: accept failed: {}", crate::io::describe(&e));
                    self.accept_paused_until = Some(now + ACCEPT_BACKOFF);
                    return;
                }
            }
        }
    }

    /// Admits a new connection within the limits, and reads what it has sent already.
    fn admit(&mut self, stream: UnixStream, now: Instant) {
        let peer = match stream
            .set_nonblocking(true)
            .and_then(|()| Peer::of(&stream))
        {
            Ok(peer) => peer,
            Err(e) => {
                warn!(
                    "control socket: cannot set up a connection: {}",
                    crate::io::describe(&e)
                );
                return;
            }
        };
        if self.admission.at_limit(peer.uid, &self.setup.limits) {
            self.make_room_for(peer.uid, now);
        }
        let admitted = self.admission.admit(peer.uid, &self.setup.limits);
        if let Admit::Refused(reason) = &admitted {
            self.refusals.refused(&peer, reason, now);
            if self.admission.too_many_refused() {
                self.evict_oldest_refused(now);
            }
        }
        let mut conn = Conn::new(stream, peer, admitted, now);
        conn.operator = self.setup.access.is_operator(&peer);
        if conn.operator {
            conn.allow_lines_of(MAX_UPLOAD_BYTES);
        }
        let id = self.next_id;
        self.next_id += 1;
        self.conns.insert(id, conn);
        self.serve_io(id, PollFlags::POLLIN, now);
    }

    /// A uid at its limit makes room for its new connection by closing its own oldest
    /// idle one (waiting for a request: none queued or running, not streaming), with a
    /// last line saying why. A flood of connections of one uid never refuses that uid's
    /// newest request, and never touches another uid's connections; with none idle the
    /// new one is refused as before.
    fn make_room_for(&mut self, uid: u32, now: Instant) {
        let oldest = self.conns.iter().find_map(|(&id, c)| {
            (c.peer.uid == uid && c.admitted == Admit::Served && c.idle()).then_some(id)
        });
        let Some(mut conn) = oldest.and_then(|id| self.conns.remove(&id)) else {
            return;
        };
        let reason = format!(
            "closed: uid {uid} opened a newer control connection over its limit of {}",
            self.setup.limits.connections_per_uid.max(1)
        );
        conn.send_line(&Response::error(reason), now);
        let _ = conn.flush(now);
        self.admission.release(uid, &conn.admitted);
    }

    /// Closes the connection over a limit kept longest (with its reason), to make room
    /// for a newer one's e-stop.
    fn evict_oldest_refused(&mut self, now: Instant) {
        let oldest = self
            .conns
            .values_mut()
            .find(|c| matches!(c.phase, Phase::Refused(_)) && !c.gone);
        if let Some(conn) = oldest {
            if let Phase::Refused(reason) = &conn.phase {
                let reason = Response::error(reason.clone());
                conn.send_line(&reason, now);
            }
            let _ = conn.flush(now);
            conn.gone = true;
        }
    }

    /// Reads, runs and answers what connection `id` is ready for.
    fn serve_io(&mut self, id: u64, revents: PollFlags, now: Instant) {
        let Some(conn) = self.conns.get_mut(&id) else {
            return;
        };
        if revents.intersects(PollFlags::POLLNVAL | PollFlags::POLLERR) {
            conn.gone = true;
            return;
        }
        if revents.intersects(PollFlags::POLLIN | PollFlags::POLLHUP) {
            if let Err(e) = conn.read() {
                debug!("control socket: read failed: {}", crate::io::describe(&e));
                conn.gone = true;
                return;
            }
            self.take_lines(id, now);
        }
        let Some(conn) = self.conns.get_mut(&id) else {
            return;
        };
        // A hang-up with all input read: the client is gone (its e-stops have run).
        if revents.contains(PollFlags::POLLHUP) && conn.eof {
            conn.gone = true;
        }
    }

    /// Runs the complete lines of connection `id` while it may take more.
    fn take_lines(&mut self, id: u64, now: Instant) {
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
    fn refused_request(&mut self, id: u64, request: Result<Request, RequestError>, now: Instant) {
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
    fn request(&mut self, id: u64, request: Result<Request, RequestError>, now: Instant) {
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
                    Job::Stream(rate_hz)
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

    /// Works through connection `id`'s queue until a request is with its worker.
    fn advance(&mut self, id: u64, now: Instant) {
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
                Job::Stream(rate_hz) => match self.admission.open_stream(conn.peer.uid) {
                    Ok(()) => {
                        conn.send_line(&Response::Telemetry { rate_hz }, now);
                        conn.phase = Phase::Streaming(Stream {
                            period: Duration::from_secs(1) / rate_hz.max(1),
                            next: now,
                        });
                    }
                    Err(reason) => {
                        conn.send_line(&Response::error(reason), now);
                        conn.phase = Phase::Closing;
                    }
                },
                Job::Call(request) => {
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
                    }
                }
            }
        }
    }

    /// Takes the workers' answers and sends them in their turn.
    fn collect_answers(&mut self, now: Instant) {
        while let Ok((id, answer)) = self.done_rx.try_recv() {
            let Some(conn) = self.conns.get_mut(&id) else {
                continue;
            };
            let flight = conn.in_flight.take();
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
            self.advance(id, now);
            self.take_lines(id, now);
        }
    }

    /// Timeouts, telemetry samples and output, for every connection.
    fn run_timers(&mut self, now: Instant) {
        let timeout = self.setup.limits.idle_timeout;
        for conn in self.conns.values_mut() {
            if conn.gone {
                continue;
            }
            if conn.stall_deadline(timeout).is_some_and(|d| now >= d) {
                debug!("control socket: a client took no output for {timeout:?}; closed");
                conn.gone = true;
                continue;
            }
            let (busy, since) = (conn.busy(), conn.idle_since);
            let mut sample_due = false;
            let last = match &mut conn.phase {
                Phase::Requests if !busy && now >= since + timeout => {
                    let secs = timeout.as_secs_f64();
                    Some(format!("no complete request within {secs} s; closing"))
                }
                Phase::Refused(reason) if now >= since + ESTOP_GRACE => Some(reason.clone()),
                Phase::Streaming(stream) if now >= stream.next => {
                    stream.next = (stream.next + stream.period).max(now);
                    sample_due = true;
                    None
                }
                _ => None,
            };
            if let Some(error) = last {
                conn.send_line(&Response::error(error), now);
                conn.phase = Phase::Closing;
            }
            if sample_due
                && conn.backlog() < STREAM_BACKLOG
                && let Some(line) = sample(self.handler)
            {
                conn.send_line(&line, now);
            }
            if conn.wants_output()
                && let Err(e) = conn.flush(now)
            {
                debug!("control socket: client gone: {}", crate::io::describe(&e));
                conn.gone = true;
            }
        }
    }

    /// Drops the finished connections and gives back what they held.
    fn reap(&mut self) {
        let finished: Vec<u64> = self
            .conns
            .iter()
            .filter(|(_, c)| c.finished())
            .map(|(&id, _)| id)
            .collect();
        for id in finished {
            if let Some(conn) = self.conns.remove(&id) {
                if matches!(conn.phase, Phase::Streaming(_)) {
                    self.admission.close_stream(conn.peer.uid);
                }
                self.admission.release(conn.peer.uid, &conn.admitted);
            }
        }
    }
}

/// The handler's latest telemetry sample; None if it has none (or panicked: logged).
fn sample<H: Handler + ?Sized>(handler: &H) -> Option<TelemetryLine> {
    panic::catch_unwind(AssertUnwindSafe(|| handler.telemetry())).unwrap_or_else(|_| {
        error!("control socket: the telemetry handler panicked (a bug in ehsd)");
        None
    })
}
