//! The control-socket server, run by the daemon on a non-real-time thread.

use std::fs;
use std::io;
use std::os::fd::AsFd;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread::{self, Scope, ScopedJoinHandle};
use std::time::{Duration, Instant};

use nix::errno::Errno;
use nix::poll::{PollFd, PollFlags, poll};
use nix::sys::socket::{AddressFamily, SockFlag, SockType, UnixAddr, connect, socket};
use nix::unistd::{Group, chown};
use serde::Serialize;
use tracing::{debug, error, warn};

use crate::io::{LineReader, POLL_SLICE, ReadError, describe, is_transient, send_all};
use crate::{MAX_REQUEST_BYTES, Request, RequestError, Response, TelemetryLine};

/// How long a client may take to send a complete request, and the write timeout.
pub const CLIENT_TIMEOUT: Duration = Duration::from_secs(2);
/// Connections served at once; further ones get [`Server::serve`]'s busy treatment.
pub const MAX_CLIENTS: usize = 8;
/// Telemetry streams open at once (fewer than [`MAX_CLIENTS`], so that commands
/// always find a free connection).
pub const MAX_TELEMETRY_STREAMS: usize = 4;
/// How long the accept thread waits for the request of a connection over the cap.
const BUSY_WAIT: Duration = Duration::from_millis(100);
/// Pause after a failed `accept` (e.g. out of file descriptors) before the next try.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// What the daemon implements to answer the socket. Called from the server's
/// connection threads, never from the real-time thread, possibly from several at
/// once; neither method should block for long.
pub trait Handler {
    /// Answers one request: forward arm/start/stop/estop/reset to the control thread
    /// (e.g. through a lock-free queue) and answer status from shared snapshots.
    ///
    /// `Request::Estop` is passed on as soon as its line is read, with no queueing or
    /// sleeping in the server; the implementation must push it straight to the control
    /// thread before doing anything else. `Request::Telemetry` never reaches `handle`:
    /// the server streams it from [`Handler::telemetry`].
    fn handle(&self, req: Request) -> Response;

    /// The latest telemetry sample, or None when none is available (nothing is sent
    /// on that tick).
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

/// Why the socket could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum BindError {
    /// The socket's directory is missing and cannot be created.
    #[error("cannot create socket directory {}: {}", dir.display(), describe(cause))]
    CreateDir {
        /// The directory.
        dir: PathBuf,
        /// The cause.
        cause: io::Error,
    },
    /// Something other than a socket is in the way.
    #[error("{} exists and is not a socket; refusing to remove it", path.display())]
    NotASocket {
        /// The socket path.
        path: PathBuf,
    },
    /// A live server (another ehsd) is listening on the path.
    #[error("another ehsd is already listening on {}", path.display())]
    InUse {
        /// The socket path.
        path: PathBuf,
    },
    /// The existing socket file could not be checked or removed.
    #[error("cannot replace the stale socket {}: {}", path.display(), describe(cause))]
    Stale {
        /// The socket path.
        path: PathBuf,
        /// The cause.
        cause: io::Error,
    },
    /// `bind(2)` failed.
    #[error("cannot bind {}: {}", path.display(), describe(cause))]
    Bind {
        /// The socket path.
        path: PathBuf,
        /// The cause.
        cause: io::Error,
    },
    /// `chmod(2)` failed.
    #[error("cannot set mode {mode:o} on {}: {}", path.display(), describe(cause))]
    Mode {
        /// The socket path.
        path: PathBuf,
        /// The requested mode.
        mode: u32,
        /// The cause.
        cause: io::Error,
    },
    /// No group has this name.
    #[error("unknown group {group:?} for the socket")]
    UnknownGroup {
        /// The group name.
        group: String,
    },
    /// The group database could not be read.
    #[error("cannot look up group {group:?}: {}", cause.desc())]
    GroupLookup {
        /// The group name.
        group: String,
        /// The cause.
        cause: Errno,
    },
    /// `chown(2)` failed.
    #[error("cannot give {} to group {group:?}: {}", path.display(), cause.desc())]
    Group {
        /// The socket path.
        path: PathBuf,
        /// The group name.
        group: String,
        /// The cause.
        cause: Errno,
    },
}

/// A bound control socket. Dropping it removes the socket file (if it is still the
/// one this server created).
#[derive(Debug)]
pub struct Server {
    listener: UnixListener,
    path: PathBuf,
    /// Device and inode of the socket file, to remove only our own on drop.
    file_id: (u64, u64),
    client_timeout: Duration,
}

impl Server {
    /// Binds the socket at `path` with permission bits `mode` (e.g. `0o660`) and, if
    /// given, the group named `group`. Creates a missing parent directory, removes a
    /// stale socket file that nothing listens on, and refuses when a live server does.
    /// Setting the group needs the privilege to `chown` (root, or membership of it).
    pub fn bind(
        path: impl AsRef<Path>,
        mode: u32,
        group: Option<String>,
    ) -> Result<Self, BindError> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
            && !dir.is_dir()
        {
            fs::create_dir_all(dir).map_err(|cause| BindError::CreateDir {
                dir: dir.to_path_buf(),
                cause,
            })?;
        }
        remove_stale(&path)?;
        let listener = UnixListener::bind(&path).map_err(|cause| BindError::Bind {
            path: path.clone(),
            cause,
        })?;
        let meta = fs::symlink_metadata(&path).map_err(|cause| BindError::Bind {
            path: path.clone(),
            cause,
        })?;
        // From here on, dropping `server` on an error removes the socket file.
        let server = Self {
            listener,
            file_id: (meta.dev(), meta.ino()),
            path,
            client_timeout: CLIENT_TIMEOUT,
        };
        fs::set_permissions(&server.path, fs::Permissions::from_mode(mode)).map_err(|cause| {
            BindError::Mode {
                path: server.path.clone(),
                mode,
                cause,
            }
        })?;
        if let Some(group) = group {
            let gid = match Group::from_name(&group) {
                Ok(Some(g)) => g.gid,
                Ok(None) => return Err(BindError::UnknownGroup { group }),
                Err(cause) => return Err(BindError::GroupLookup { group, cause }),
            };
            chown(&server.path, None, Some(gid)).map_err(|cause| BindError::Group {
                path: server.path.clone(),
                group,
                cause,
            })?;
        }
        server
            .listener
            .set_nonblocking(true)
            .map_err(|cause| BindError::Bind {
                path: server.path.clone(),
                cause,
            })?;
        Ok(server)
    }

    /// Sets how long a client may take to send a complete request (and to take a
    /// response) before it is disconnected; [`CLIENT_TIMEOUT`] by default.
    pub fn with_client_timeout(mut self, timeout: Duration) -> Self {
        self.client_timeout = timeout.max(Duration::from_millis(1));
        self
    }

    /// The socket path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Serves clients until `shutdown` becomes true, then waits for the open
    /// connections to close (each notices within 100 ms) and returns.
    ///
    /// Each connection gets its own thread (at most [`MAX_CLIENTS`]) and may send
    /// several requests, one per line, each answered in order. A request that cannot
    /// be parsed gets an error response and the connection is closed. When all
    /// threads are busy, the accept thread itself waits up to 100 ms for the new
    /// client's request: an `estop` is still executed, anything else is told that the
    /// daemon is busy. A panic in the handler is logged and ends only that connection
    /// (with an "internal error" answer where one can still be given).
    /// Returns an error only if the listening socket itself fails.
    pub fn serve(&self, handler: impl Handler + Sync, shutdown: &AtomicBool) -> io::Result<()> {
        let ctx = Context {
            handler: &handler,
            shutdown,
            timeout: self.client_timeout,
            clients: AtomicUsize::new(0),
            streams: AtomicUsize::new(0),
        };
        thread::scope(|scope| {
            let mut workers = Vec::new();
            let result = self.accept_loop(scope, &ctx, &mut workers);
            for worker in workers {
                join(worker);
            }
            result
        })
    }

    fn accept_loop<'scope, H: Handler + Sync>(
        &self,
        scope: &'scope Scope<'scope, '_>,
        ctx: &'scope Context<'scope, H>,
        workers: &mut Vec<ScopedJoinHandle<'scope, ()>>,
    ) -> io::Result<()> {
        while !ctx.shutdown.load(Ordering::Acquire) {
            reap(workers);
            if poll_fd(&self.listener, PollFlags::POLLIN, POLL_SLICE)?.is_empty() {
                continue;
            }
            let stream = match self.listener.accept() {
                Ok((stream, _)) => stream,
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock
                            | io::ErrorKind::Interrupted
                            | io::ErrorKind::ConnectionAborted
                    ) =>
                {
                    continue;
                }
                Err(e) => {
                    warn!("control socket: accept failed: {}", describe(&e));
                    thread::sleep(ACCEPT_BACKOFF);
                    continue;
                }
            };
            if let Err(e) = stream.set_nonblocking(false) {
                warn!(
                    "control socket: cannot configure a connection: {}",
                    describe(&e)
                );
                continue;
            }
            let Some(slot) = Slot::take(&ctx.clients, MAX_CLIENTS) else {
                busy(ctx, &stream);
                continue;
            };
            let spawned =
                thread::Builder::new()
                    .name("ehsd-ctl".into())
                    .spawn_scoped(scope, move || {
                        let _slot = slot;
                        serve_connection(ctx, &stream);
                    });
            match spawned {
                Ok(worker) => workers.push(worker),
                Err(e) => warn!("control socket: cannot start a connection thread: {e}"),
            }
        }
        Ok(())
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let ours =
            fs::symlink_metadata(&self.path).is_ok_and(|m| (m.dev(), m.ino()) == self.file_id);
        if ours && let Err(e) = fs::remove_file(&self.path) {
            warn!("cannot remove {}: {}", self.path.display(), describe(&e));
        }
    }
}

/// Removes `path` if it is a socket that nothing listens on; refuses if something does.
fn remove_stale(path: &Path) -> Result<(), BindError> {
    let stale = |cause| BindError::Stale {
        path: path.to_path_buf(),
        cause,
    };
    let meta = match fs::symlink_metadata(path) {
        Ok(meta) => meta,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(stale(e)),
    };
    if !meta.file_type().is_socket() {
        return Err(BindError::NotASocket {
            path: path.to_path_buf(),
        });
    }
    if is_listening(path).map_err(stale)? {
        return Err(BindError::InUse {
            path: path.to_path_buf(),
        });
    }
    fs::remove_file(path).map_err(stale)
}

/// Probes with a non-blocking connect, which cannot hang on a stuck server.
fn is_listening(path: &Path) -> io::Result<bool> {
    let fd = socket(
        AddressFamily::Unix,
        SockType::Stream,
        SockFlag::SOCK_NONBLOCK | SockFlag::SOCK_CLOEXEC,
        None,
    )?;
    let addr = UnixAddr::new(path)?;
    match connect(std::os::fd::AsRawFd::as_raw_fd(&fd), &addr) {
        Ok(()) | Err(Errno::EAGAIN | Errno::EINPROGRESS) => Ok(true),
        Err(Errno::ECONNREFUSED) => Ok(false),
        Err(e) => Err(e.into()),
    }
}

/// Polls `fd` for `events` for up to `timeout` (rounded up to whole ms, at most 65 s);
/// the returned events are empty on a timeout or an interrupted wait. Hang-ups and
/// errors are reported whatever `events` asks for.
fn poll_fd(fd: &impl AsFd, events: PollFlags, timeout: Duration) -> io::Result<PollFlags> {
    let ms = u16::try_from(timeout.as_micros().div_ceil(1000)).unwrap_or(u16::MAX);
    let mut fds = [PollFd::new(fd.as_fd(), events)];
    match poll(&mut fds, ms) {
        Ok(0) | Err(Errno::EINTR) => Ok(PollFlags::empty()),
        Ok(_) => Ok(fds[0].revents().unwrap_or(PollFlags::empty())),
        Err(e) => Err(e.into()),
    }
}

/// Joins finished connection threads.
fn reap(workers: &mut Vec<ScopedJoinHandle<'_, ()>>) {
    let mut i = 0;
    while i < workers.len() {
        if workers[i].is_finished() {
            join(workers.swap_remove(i));
        } else {
            i += 1;
        }
    }
}

fn join(worker: ScopedJoinHandle<'_, ()>) {
    if worker.join().is_err() {
        error!("control socket: a connection thread panicked (a bug in ehsd); connection dropped");
    }
}

/// Shared by the accept loop and the connection threads.
struct Context<'a, H> {
    handler: &'a H,
    shutdown: &'a AtomicBool,
    timeout: Duration,
    clients: AtomicUsize,
    streams: AtomicUsize,
}

/// One unit of a capped counter, given back on drop (also when a thread panics).
struct Slot<'a>(&'a AtomicUsize);

impl<'a> Slot<'a> {
    fn take(counter: &'a AtomicUsize, cap: usize) -> Option<Self> {
        counter
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < cap).then_some(n + 1)
            })
            .ok()
            .map(|_| Self(counter))
    }
}

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Serialises `value` as one line. Never fails: the protocol's types always encode.
fn encode(value: &impl Serialize) -> Vec<u8> {
    let mut line = serde_json::to_vec(value).unwrap_or_else(|e| {
        error!("control socket: cannot encode a response: {e}");
        br#"{"ok":false,"error":"internal error: cannot encode the response"}"#.to_vec()
    });
    line.push(b'\n');
    line
}

fn reply(stream: &UnixStream, response: &Response) -> io::Result<()> {
    send_all(stream, &encode(response))
}

fn reply_error(stream: &UnixStream, error: impl Into<String>) {
    if let Err(e) = reply(stream, &Response::error(error)) {
        debug!("control socket: cannot send an error: {}", describe(&e));
    }
}

/// The answer when the handler panicked.
const INTERNAL_ERROR: &str = "internal error in ehsd (see its log); closing";

/// Runs the handler; None if it panicked (logged), so that a handler bug cannot take
/// the server down.
fn call<H: Handler>(handler: &H, request: Request) -> Option<Response> {
    match panic::catch_unwind(AssertUnwindSafe(|| handler.handle(request))) {
        Ok(response) => Some(response),
        Err(_) => {
            error!("control socket: the request handler panicked (a bug in ehsd)");
            None
        }
    }
}

/// Answers a connection over the cap from the accept thread: only `estop` is run.
fn busy<H: Handler>(ctx: &Context<'_, H>, stream: &UnixStream) {
    if let Err(e) = stream.set_write_timeout(Some(BUSY_WAIT)) {
        debug!("control socket: {}", describe(&e));
        return;
    }
    let mut reader = LineReader::new(MAX_REQUEST_BYTES);
    let line = reader.read_line(stream, Instant::now() + BUSY_WAIT, None);
    let response = match line.map(|l| l.map(|l| Request::from_line(&l))) {
        Ok(Some(Ok(Request::Estop))) => {
            call(ctx.handler, Request::Estop).unwrap_or_else(|| Response::error(INTERNAL_ERROR))
        }
        _ => Response::error(format!(
            "ehsd is busy ({MAX_CLIENTS} control connections open); try again"
        )),
    };
    if let Err(e) = reply(stream, &response) {
        debug!(
            "control socket: cannot answer a busy connection: {}",
            describe(&e)
        );
    }
}

fn serve_connection<H: Handler>(ctx: &Context<'_, H>, stream: &UnixStream) {
    if let Err(e) = stream.set_write_timeout(Some(ctx.timeout)) {
        debug!("control socket: {}", describe(&e));
        return;
    }
    let mut reader = LineReader::new(MAX_REQUEST_BYTES);
    loop {
        let deadline = Instant::now() + ctx.timeout;
        let line = match reader.read_line(stream, deadline, Some(ctx.shutdown)) {
            Ok(Some(line)) => line,
            Ok(None) | Err(ReadError::Shutdown) => return,
            Err(ReadError::TimedOut) => {
                let secs = ctx.timeout.as_secs_f64();
                reply_error(
                    stream,
                    format!("no complete request within {secs} s; closing"),
                );
                return;
            }
            Err(ReadError::TooLong) => {
                warn!(
                    "control socket: rejected a request: {}",
                    RequestError::TooLong
                );
                reply_error(stream, RequestError::TooLong.to_string());
                return;
            }
            Err(ReadError::Io(e)) => {
                debug!("control socket: read failed: {}", describe(&e));
                return;
            }
        };
        let request = match Request::from_line(&line) {
            Ok(request) => request,
            Err(e) => {
                warn!("control socket: rejected a request: {e}");
                reply_error(stream, e.to_string());
                return;
            }
        };
        if let Some(rate_hz) = request.telemetry_rate_hz() {
            stream_telemetry(ctx, stream, rate_hz);
            return;
        }
        let Some(response) = call(ctx.handler, request) else {
            reply_error(stream, INTERNAL_ERROR);
            return;
        };
        if let Err(e) = reply(stream, &response) {
            debug!("control socket: cannot send a response: {}", describe(&e));
            return;
        }
    }
}

/// Sends telemetry at `rate_hz` until the client hangs up, stops reading (write
/// timeout), or the server shuts down.
fn stream_telemetry<H: Handler>(ctx: &Context<'_, H>, stream: &UnixStream, rate_hz: u32) {
    let Some(_slot) = Slot::take(&ctx.streams, MAX_TELEMETRY_STREAMS) else {
        reply_error(
            stream,
            format!("too many telemetry streams ({MAX_TELEMETRY_STREAMS} open); try again later"),
        );
        return;
    };
    if reply(stream, &Response::Telemetry { rate_hz }).is_err() {
        return;
    }
    let period = Duration::from_secs(1) / rate_hz.max(1);
    let mut next = Instant::now();
    let mut client_done_sending = false;
    loop {
        if let Some(line) = ctx.handler.telemetry()
            && let Err(e) = send_all(stream, &encode(&line))
        {
            debug!("control socket: telemetry client gone: {}", describe(&e));
            return;
        }
        // Keep the schedule, but do not burst to catch up after a stall.
        next = (next + period).max(Instant::now());
        if !wait_until(ctx, stream, next, &mut client_done_sending) {
            return;
        }
    }
}

/// Waits until `until` while watching the client; false if it hung up or the server is
/// shutting down. Bytes the client sends are discarded, and its half-close (it has no
/// more requests, e.g. `socat` at the end of its input) is not a hang-up.
fn wait_until<H>(
    ctx: &Context<'_, H>,
    stream: &UnixStream,
    until: Instant,
    eof: &mut bool,
) -> bool {
    loop {
        if ctx.shutdown.load(Ordering::Acquire) {
            return false;
        }
        let now = Instant::now();
        if now >= until {
            return true;
        }
        let events = if *eof {
            PollFlags::empty()
        } else {
            PollFlags::POLLIN
        };
        let revents = match poll_fd(stream, events, (until - now).min(POLL_SLICE)) {
            Ok(revents) => revents,
            Err(e) => {
                debug!("control socket: poll failed: {}", describe(&e));
                return false;
            }
        };
        if revents.intersects(PollFlags::POLLHUP | PollFlags::POLLERR | PollFlags::POLLNVAL) {
            return false;
        }
        if revents.contains(PollFlags::POLLIN) {
            let mut scratch = [0u8; 256];
            match io::Read::read(&mut &*stream, &mut scratch) {
                Ok(0) => *eof = true,
                Ok(_) => {}
                Err(e) if is_transient(&e) => {}
                Err(_) => return false,
            }
        }
    }
}
