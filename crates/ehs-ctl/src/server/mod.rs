//! The control-socket server, run by the daemon on a non-real-time thread.
//!
//! One I/O thread polls every connection (nonblocking, each with its own buffers), so
//! no client waits on another: a silent or slow client holds only its own connection.
//! Requests for the handler run on a thread of their connection's own ([`worker`]);
//! `estop` runs on the I/O thread as soon as its line is read. Each connection's peer
//! credentials (`SO_PEERCRED`) decide what it may ask ([`Access`]) and count against
//! its uid's connection limit ([`Limits`]); operator commands and refusals go in the
//! audit trail ([`audit`]).

use std::fmt;
use std::io;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::thread;

mod access;
mod audit;
mod bind;
mod clock;
mod connection;
mod event_loop;
mod limits;
mod worker;

pub use access::{Access, AccessError, OperatorGroup, Peer};
pub use bind::BindError;
pub use clock::{Clock, SystemClock};
pub use limits::{
    CLIENT_TIMEOUT, DEFAULT_CONNECTIONS_PER_UID, ESTOP_GRACE, Limits, MAX_CONNECTIONS,
    MAX_TELEMETRY_STREAMS, MAX_TELEMETRY_STREAMS_PER_UID,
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
    /// called on the server's I/O thread the moment its line is read, ahead of
    /// anything queued: push it straight to the control thread and return, never
    /// block. Operator commands reach `handle` only from operators
    /// ([`Request::needs_operator`], [`Access`]). `Request::Telemetry` never reaches
    /// `handle`: the server streams it from [`Handler::telemetry`].
    fn handle(&self, req: Request) -> Response;

    /// The latest telemetry sample, or None when none is available (nothing is sent
    /// on that tick). Called on the I/O thread: must not block.
    fn telemetry(&self) -> Option<TelemetryLine>;
}

impl<T: Handler + ?Sized> Handler for &T {
    fn handle(&self, req: Request) -> Response {
        (**self).handle(req)
    }

    fn telemetry(&self) -> Option<TelemetryLine> {
        (**self).telemetry()
    }
}

/// A bound control socket. Dropping it removes the socket file (if it is still the
/// one this server created).
pub struct Server {
    bound: Bound,
    access: Access,
    limits: Limits,
    clock: Arc<dyn Clock>,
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
    /// Binds the socket at `path` with permission bits `mode` (e.g. `0o660`) and, if
    /// given, the group named `group`. Creates a missing parent directory, removes a
    /// stale socket file that nothing listens on, and refuses when a live server does.
    /// Setting the group needs the privilege to `chown` (root, or membership of it).
    ///
    /// Operators are root and this process's effective uid until [`Self::with_access`]
    /// says otherwise; the limits are [`Limits::default`].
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
            limits: Limits::default(),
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
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = Limits {
            connections_per_uid: limits.connections_per_uid.max(1),
            idle_timeout: limits.idle_timeout.max(std::time::Duration::from_millis(1)),
        };
        self
    }

    /// Sets the clock the timeouts and the telemetry schedule read ([`SystemClock`]
    /// by default); for tests that drive the server's time.
    pub fn with_clock(mut self, clock: Arc<dyn Clock>) -> Self {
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
    /// A connection may send several requests, one per line, answered in order. A
    /// request that cannot be parsed gets an error and the connection is closed; so
    /// does a connection without a complete request within the idle timeout. A uid at
    /// its limit makes room by closing its own oldest idle connection; with none idle,
    /// a connection over its uid's limit, or over [`MAX_CONNECTIONS`], may still send
    /// an `estop` within 100 ms; anything else is told that the daemon is busy. A panic
    /// in the handler is logged and ends only that connection (with an "internal
    /// error" answer). Returns an error only if the server's own sockets fail.
    pub fn serve(&self, handler: impl Handler + Sync, shutdown: &AtomicBool) -> io::Result<()> {
        let handler = &handler;
        thread::scope(|scope| {
            let setup = Setup {
                listener: &self.bound.listener,
                shutdown,
                clock: &*self.clock,
                access: &self.access,
                limits: self.limits,
            };
            EventLoop::new(setup, handler, scope)?.run()
        })
    }
}
