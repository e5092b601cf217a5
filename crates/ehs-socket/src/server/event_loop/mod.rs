//! The I/O thread: one `poll` over the listener, the wake-up socket and every
//! connection, all nonblocking. Nothing here waits on a client or on the handler:
//! requests go to their connection's worker when their uid has a turn free
//! ([`requests`]), except `estop`, which the handler runs right here as soon as its
//! line is read. Room for new connections and the timeouts are in [`room`].

mod requests;
mod room;

use std::collections::{BTreeMap, HashMap};
use std::io;
use std::os::fd::AsFd;
use std::os::unix::net::{UnixListener, UnixStream};
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::Scope;
use std::time::Duration;

use crate::server::clock::Moment;

use nix::errno::Errno;
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use tracing::{debug, error, warn};

use super::Handler;
use super::access::{Access, Peer};
use super::audit::Refusals;
use super::clock::ServerClock;
use super::connection::{Conn, Phase};
use super::limits::{Admission, Admit, ESTOP_GRACE, SocketLimits};
use super::worker::{self, Done, Wake, Wakeup};
use crate::{MAX_UPLOAD_BYTES, TelemetryLine};

/// Longest wait in `poll`, so that the shutdown flag and an injected clock are seen.
const POLL_SLICE: Duration = Duration::from_millis(100);
/// Connections accepted per turn of the loop.
const ACCEPT_BATCH: usize = 32;
/// Pause after a failed `accept` (e.g. out of file descriptors) before the next try.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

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
    pub(crate) clock: &'a ServerClock,
    pub(crate) access: &'a Access,
    pub(crate) limits: SocketLimits,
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
    accept_paused_until: Option<Moment>,
    /// Connections closed with a request still with their worker, by id: their uid's
    /// turn is held until the handler returns.
    orphans: HashMap<u64, u32>,
    /// Uids with a turn over, to pass on ([`EventLoop::hand_on_turns`]).
    handoffs: Vec<u32>,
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
            orphans: HashMap::new(),
            handoffs: Vec::new(),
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
        let now = Moment::now(self.setup.clock);
        let timeout = self.poll_timeout(now);
        let ready = self.poll(now, timeout)?;
        let now = Moment::now(self.setup.clock);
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
        self.hand_on_turns(now);
        Ok(())
    }

    /// Polls the listener, the wake-up socket and every connection.
    fn poll(&self, now: Moment, timeout: Duration) -> io::Result<Ready> {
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
    fn poll_timeout(&self, now: Moment) -> Duration {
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
    fn accept(&mut self, now: Moment) {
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
    fn admit(&mut self, stream: UnixStream, now: Moment) {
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
        if self.admission.full() {
            self.make_room_for(peer.uid, now);
        }
        let admitted = self.admission.admit(peer.uid);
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

    /// Reads, runs and answers what connection `id` is ready for.
    fn serve_io(&mut self, id: u64, revents: PollFlags, now: Moment) {
        let Some(conn) = self.conns.get_mut(&id) else {
            return;
        };
        if revents.intersects(PollFlags::POLLNVAL | PollFlags::POLLERR) {
            conn.gone = true;
            return;
        }
        if revents.intersects(PollFlags::POLLIN | PollFlags::POLLHUP) {
            if let Err(e) = conn.read(now) {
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

    /// Drops the finished connections and gives back what they held.
    fn reap(&mut self) {
        let finished: Vec<u64> = self
            .conns
            .iter()
            .filter(|(_, c)| c.finished())
            .map(|(&id, _)| id)
            .collect();
        for id in finished {
            self.remove(id);
        }
    }

    /// Drops connection `id` and gives back what it held: its place among the
    /// connections, its stream slot, its place in its uid's queue; a turn it holds
    /// passes on when its worker returns (or now, if it holds one unused).
    fn remove(&mut self, id: u64) -> Option<Conn> {
        let conn = self.conns.remove(&id)?;
        let uid = conn.peer.uid;
        if matches!(conn.phase, Phase::Streaming(_)) {
            self.admission.close_stream(uid);
        }
        self.admission.release(uid, &conn.admitted);
        if conn.waiting {
            self.admission.forget_waiting(uid, id);
        }
        if conn.in_flight.is_some() {
            self.orphans.insert(id, uid);
        } else if conn.turn_granted {
            self.handoffs.push(uid);
        }
        Some(conn)
    }
}

/// The handler's latest telemetry sample of `joint`; None if it has none (or panicked:
/// logged); why not, if it refuses to stream that joint.
fn sample<H: Handler + ?Sized>(
    handler: &H,
    joint: Option<&str>,
) -> Result<Option<TelemetryLine>, String> {
    panic::catch_unwind(AssertUnwindSafe(|| handler.telemetry(joint))).unwrap_or_else(|_| {
        error!("control socket: the telemetry handler panicked (a bug in ehsd)");
        Ok(None)
    })
}
