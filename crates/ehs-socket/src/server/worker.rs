//! Handler calls off the I/O thread: each connection with a request for the handler
//! gets its own thread, so a slow answer keeps only its own connection waiting.

use std::io::{self, Read};
use std::os::unix::net::UnixStream;
use std::panic::{self, AssertUnwindSafe};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::Scope;

use nix::sys::socket::{MsgFlags, send};
use tracing::error;

use super::Handler;
use crate::{Request, Response};

/// A handler's answer for connection `id`; None if the handler panicked.
pub(crate) type Done = (u64, Option<Response>);

/// Wakes the I/O thread's `poll` (a socket pair: one byte per wake-up).
#[derive(Clone, Debug)]
pub(crate) struct Wake(Arc<UnixStream>);

/// The I/O thread's end of [`Wake`].
#[derive(Debug)]
pub(crate) struct Wakeup(UnixStream);

/// A connected [`Wake`] and [`Wakeup`].
pub(crate) fn wake_pair() -> io::Result<(Wake, Wakeup)> {
    let (tx, rx) = UnixStream::pair()?;
    tx.set_nonblocking(true)?;
    rx.set_nonblocking(true)?;
    Ok((Wake(Arc::new(tx)), Wakeup(rx)))
}

impl Wake {
    /// Makes the I/O thread's next `poll` return (a full pipe means it will already).
    pub(crate) fn wake(&self) {
        let _ = send(
            std::os::fd::AsRawFd::as_raw_fd(&*self.0),
            &[1],
            MsgFlags::MSG_NOSIGNAL | MsgFlags::MSG_DONTWAIT,
        );
    }
}

impl Wakeup {
    /// The socket to poll.
    pub(crate) fn socket(&self) -> &UnixStream {
        &self.0
    }

    /// Consumes the pending wake-ups.
    pub(crate) fn drain(&self) {
        let mut buf = [0u8; 64];
        while matches!((&self.0).read(&mut buf), Ok(n) if n > 0) {}
    }
}

/// Runs the handler; None if it panicked (logged), so that a handler bug cannot take
/// the server down.
pub(crate) fn call<H: Handler + ?Sized>(handler: &H, request: Request) -> Option<Response> {
    match panic::catch_unwind(AssertUnwindSafe(|| handler.handle(request))) {
        Ok(response) => Some(response),
        Err(_) => {
            error!("control socket: the request handler panicked (a bug in ehsd)");
            None
        }
    }
}

/// One connection's handler thread: it answers that connection's requests in order and
/// ends when the connection drops it.
#[derive(Debug)]
pub(crate) struct Worker {
    jobs: Sender<Request>,
}

impl Worker {
    /// Starts the thread for connection `id`; answers go to `done`, then `wake`.
    pub(crate) fn spawn<'scope, H: Handler + Sync>(
        scope: &'scope Scope<'scope, '_>,
        handler: &'scope H,
        id: u64,
        done: Sender<Done>,
        wake: Wake,
    ) -> io::Result<Self> {
        let (jobs, rx): (Sender<Request>, Receiver<Request>) = channel();
        std::thread::Builder::new()
            .name("ehsd-ctl".into())
            .spawn_scoped(scope, move || {
                for request in rx {
                    let answer = call(handler, request);
                    if done.send((id, answer)).is_err() {
                        return;
                    }
                    wake.wake();
                }
            })?;
        Ok(Self { jobs })
    }

    /// Hands `request` to the thread; false if it has ended.
    pub(crate) fn call(&self, request: Request) -> bool {
        self.jobs.send(request).is_ok()
    }
}
