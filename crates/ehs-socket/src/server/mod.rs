//! The control-socket server, run by the daemon on a non-real-time thread.
//!
//! One I/O thread polls every connection (nonblocking, each with its own buffers), so
//! no client waits on another: a silent or slow client holds only its own connection.
//! Requests for the handler run on a thread of their connection's own ([`worker`]),
//! each when its uid has a turn free ([`SocketLimits`]); `estop` runs on the I/O thread as
//! soon as its line is read. Each connection's peer credentials (`SO_PEERCRED`) decide
//! what it may ask ([`Access`]); operator commands and refusals go in the audit trail
//! ([`audit`]). Beside it, the e-stop socket has a thread of its own ([`estop`]).

use std::fmt;
use std::io;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread;

use tracing::error;

mod access;
mod audit;
mod bind;
mod clock;
mod connection;
mod estop;
mod event_loop;
mod limits;
mod place;
mod worker;

pub use access::{Access, AccessError, OperatorGroup, Peer};
pub use bind::BindError;
pub use clock::{Clock, ServerClock, SystemClock};
pub use limits::{
    CLIENT_TIMEOUT, DEFAULT_CONNECTIONS_PER_UID, ESTOP_GRACE, MAX_CONNECTIONS,
    MAX_TELEMETRY_STREAMS, MAX_TELEMETRY_STREAMS_PER_UID, QUIET_GRACE, SocketLimits,
};

use crate::{Request, Response, TelemetryLine};
use bind::Bound;
use event_loop::{EventLoop, Setup};

/// What the daemon implements to answer the socket. Never called from the real-time
/// thread; possibly from several threads at once.
pub trait Handler {
    /// Answers one request: forward arm/start/stop/reset/... to the control thread
    /// (e.g. through a lock-free queue) and answer status from shared snapshots.
    ///
    /// Each connection's requests come in order from a thread of that connection's
    /// own, so a slow answer delays only its own client. `Request::Estop` instead is
    /// called on the server's e-stop thread (the e-stop socket) or its I/O thread (an
    /// `estop` line on the control socket) the moment it is read, ahead of anything
    /// queued, possibly from both at once: push it straight to the control thread and
    /// return, never block. Operator commands reach `handle` only from operators
    /// ([`Request::needs_operator`], [`Access`]). `Request::Telemetry` never reaches
    /// `handle`: the server streams it from [`Handler::telemetry`].
    fn handle(&self, req: Request) -> Response;

    /// The latest telemetry sample of `joint` (`None`: not named), or None when none
    /// is available (nothing is sent on that tick); an error (sent to the client, the
    /// stream refused) for a joint it does not drive, or no joint named where it drives
    /// several. Called on the I/O thread: must not block.
    fn telemetry(&self, joint: Option<&str>) -> Result<Option<TelemetryLine>, String>;
}

impl<T: Handler + ?Sized> Handler for &T {
    fn handle(&self, req: Request) -> Response {
        (**self).handle(req)
    }

    fn telemetry(&self, joint: Option<&str>) -> Result<Option<TelemetryLine>, String> {
        (**self).telemetry(joint)
    }
}

/// A bound control socket. Dropping it removes the socket file (if it is still the
/// one this server created).
pub struct Server {
    bound: Bound,
    access: Access,
    limits: SocketLimits,
    clock: Arc<ServerClock>,
}

impl fmt::Debug for Server {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Server")
            .field("path", &self.bound.path)
            .field("access", &self.access)
            .field("limits", &self.limits)
            .finish_non_exhaustive()
    }
}

impl Server {
    /// Binds the control socket at `path` and the e-stop socket beside it
    /// ([`crate::estop_socket_path`]) with permission bits `mode` (e.g. `0o660`) and,
    /// if given, the group named `group`. Creates a missing parent directory, removes a
    /// stale socket file that nothing is bound to, and refuses a live socket (saying
    /// whose it is and who serves it), a symbolic link (never followed) or any other
    /// file at either path. Each socket gets its mode and group under a private name
    /// and is then linked into place, so that nobody else writing in the directory can
    /// redirect them. Setting the group needs the privilege to `chown` (root, or
    /// membership of it).
    ///
    /// Operators are root and this process's effective uid until [`Self::with_access`]
    /// says otherwise; the limits are [`SocketLimits::default`].
    pub fn bind(
        path: impl AsRef<Path>,
        mode: u32,
        group: Option<String>,
    ) -> Result<Self, BindError> {
        let bound = Bound::new(path.as_ref(), mode, group)?;
        let access = Access::for_daemon(None).expect("no group to look up");
        Ok(Self {
            bound,
            access,
            limits: SocketLimits::default(),
            clock: Arc::new(SystemClock),
        })
    }

    /// Sets who may send operator commands (e.g. [`Access::for_daemon`] with the
    /// configured operator group).
    pub fn with_access(mut self, access: Access) -> Self {
        self.access = access;
        self
    }

    /// Sets the per-client limits.
    pub fn with_limits(mut self, limits: SocketLimits) -> Self {
        self.limits = SocketLimits {
            connections_per_uid: limits.connections_per_uid.max(1),
            idle_timeout: limits.idle_timeout.max(std::time::Duration::from_millis(1)),
        };
        self
    }

    /// Sets the clock the timeouts and the telemetry schedule read ([`SystemClock`]
    /// by default); for tests that drive the server's time.
    pub fn with_clock(mut self, clock: Arc<ServerClock>) -> Self {
        self.clock = clock;
        self
    }

    /// Who may send operator commands, e.g. `root, uid 998 or members of group ops`.
    pub fn operators(&self) -> &str {
        self.access.operators()
    }

    /// The socket path.
    pub fn path(&self) -> &Path {
        &self.bound.path
    }

    /// Serves clients until `shutdown` becomes true (seen within 100 ms), then closes
    /// every connection, waits for handler calls still running, and returns.
    ///
    /// The e-stop socket runs every `estop` datagram on a thread of its own. On the
    /// control socket, a connection may send several requests, one per line, answered
    /// in order. A request that cannot be parsed gets an error and the connection is
    /// closed; so does a connection without a complete request within the idle
    /// timeout. A request for the handler waits while its uid has
    /// [`SocketLimits::connections_per_uid`] of them running, and is never refused for it.
    /// With [`MAX_CONNECTIONS`] open, a new connection makes room by closing one quiet
    /// for [`QUIET_GRACE`] of the uid holding the most; with none such it may still
    /// send an `estop` within 100 ms, and anything else is told that the daemon is
    /// busy. A panic in the handler is logged and ends only that connection (with an
    /// "internal error" answer). Returns an error only if the server's own sockets
    /// fail.
    pub fn serve(&self, handler: impl Handler + Sync, shutdown: &AtomicBool) -> io::Result<()> {
        let handler = &handler;
        let ended = AtomicBool::new(false);
        thread::scope(|scope| {
            let estop = thread::Builder::new()
                .name("ehsd-estop".into())
                .spawn_scoped(scope, || {
                    let served =
                        estop::serve(&self.bound.estop, handler, &*self.clock, shutdown, &ended);
                    if let Err(e) = &served {
                        error!("e-stop socket failed: {}", crate::io::describe(e));
                    }
                    served
                })?;
            let setup = Setup {
                listener: &self.bound.listener,
                shutdown,
                clock: &*self.clock,
                access: &self.access,
                limits: self.limits,
            };
            let served = EventLoop::new(setup, handler, scope).and_then(|mut l| l.run());
            ended.store(true, Ordering::Release);
            let estop = estop
                .join()
                .unwrap_or_else(|_| Err(io::Error::other("panicked")));
            served.and(estop)
        })
    }
}
