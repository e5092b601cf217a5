//! The e-stop socket ([`crate::estop_socket_path`]): a datagram socket beside the
//! control socket, served by a thread of its own, that takes one request, `estop`.
//! There is no connection to hold, so no limit to refuse it and nothing that a flood
//! of the control socket (connections, requests, from any uid) can crowd out; a flood
//! of the e-stop socket itself is a flood of e-stops, or of junk read and answered in
//! turn. Each datagram is one request line; the answer goes back to its sender's
//! address (`ehsctl` binds one), with the kernel's credentials on it for the client
//! to check.

use std::io::{self, IoSliceMut};
use std::mem;
use std::os::fd::{AsFd, AsRawFd};
use std::os::unix::net::UnixDatagram;
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};

use nix::errno::Errno;
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::socket::{
    ControlMessageOwned, MsgFlags, SockaddrLike, UnixAddr, UnixCredentials, recvmsg, sendto,
};
use tracing::error;

use super::Handler;
use super::access::Peer;
use super::audit::Estops;
use super::clock::{Moment, ServerClock};
use super::connection::encode;
use super::worker;
use crate::{MAX_REQUEST_BYTES, Request, RequestError, Response};

/// Longest wait in `poll`, so that the shutdown flags are seen.
const POLL_SLICE_MS: u16 = 100;
/// Datagrams read per wake-up before the flags are looked at again.
const BATCH: usize = 256;
/// The answer when ehsd failed answering (logged).
const INTERNAL_ERROR: &str = "internal error in ehsd (see its log): the e-stop is not confirmed";

/// One datagram as received.
struct Datagram {
    len: usize,
    truncated: bool,
    from: Option<UnixAddr>,
    peer: Option<Peer>,
}

/// Serves the e-stop socket until `shutdown` or `ended` is raised (seen within
/// 100 ms); an error only if `poll` itself fails.
pub(crate) fn serve<H: Handler + ?Sized>(
    socket: &UnixDatagram,
    handler: &H,
    clock: &ServerClock,
    shutdown: &AtomicBool,
    ended: &AtomicBool,
) -> io::Result<()> {
    let mut buf = vec![0u8; MAX_REQUEST_BYTES + 2];
    let mut cmsg = nix::cmsg_space!(UnixCredentials);
    let mut log = Estops::default();
    while !shutdown.load(Ordering::Acquire) && !ended.load(Ordering::Acquire) {
        let mut fds = [PollFd::new(socket.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::from(POLL_SLICE_MS)) {
            Ok(_) | Err(Errno::EINTR) => {}
            Err(e) => return Err(e.into()),
        }
        for _ in 0..BATCH {
            let Some(datagram) = receive(socket, &mut buf, &mut cmsg)? else {
                break;
            };
            // A bug answering one datagram must not end the e-stop socket.
            let answered = panic::catch_unwind(AssertUnwindSafe(|| {
                answer(handler, &buf[..datagram.len], &datagram, clock, &mut log)
            }));
            let answer = answered.unwrap_or_else(|_| {
                error!("e-stop socket: answering a datagram panicked (a bug in ehsd)");
                Response::error(INTERNAL_ERROR)
            });
            if let Some(to) = &datagram.from {
                // A sender that takes no answer loses it, nothing else.
                let flags = MsgFlags::MSG_DONTWAIT | MsgFlags::MSG_NOSIGNAL;
                let _ = sendto(socket.as_raw_fd(), &encode(&answer), to, flags);
            }
        }
    }
    Ok(())
}

/// The next datagram, None when there is none (or the read was interrupted).
fn receive(socket: &UnixDatagram, buf: &mut [u8], cmsg: &mut [u8]) -> io::Result<Option<Datagram>> {
    let mut iov = [IoSliceMut::new(buf)];
    let flags = MsgFlags::MSG_DONTWAIT | MsgFlags::MSG_CMSG_CLOEXEC;
    let msg = match recvmsg::<UnixAddr>(socket.as_raw_fd(), &mut iov, Some(cmsg), flags) {
        Ok(msg) => msg,
        Err(Errno::EAGAIN | Errno::EINTR) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let peer = msg.cmsgs().ok().and_then(|mut cmsgs| {
        cmsgs.find_map(|c| match c {
            ControlMessageOwned::ScmCredentials(c) => Some(Peer {
                uid: c.uid(),
                gid: c.gid(),
                pid: c.pid(),
            }),
            _ => None,
        })
    });
    // An unnamed sender (no address to answer) comes with an address no longer than
    // its family; nix's accessors must not see it (they assert on it).
    let from = msg
        .address
        .filter(|a| a.len() as usize > mem::size_of::<nix::libc::sa_family_t>());
    Ok(Some(Datagram {
        len: msg.bytes,
        truncated: msg.flags.contains(MsgFlags::MSG_TRUNC) || msg.bytes > MAX_REQUEST_BYTES + 1,
        from,
        peer,
    }))
}

/// Runs an `estop` (logged); anything else is answered with why not.
fn answer<H: Handler + ?Sized>(
    handler: &H,
    bytes: &[u8],
    datagram: &Datagram,
    clock: &ServerClock,
    log: &mut Estops,
) -> Response {
    let line = bytes.strip_suffix(b"\n").unwrap_or(bytes);
    let request = if datagram.truncated {
        Err(RequestError::TooLong)
    } else {
        Request::from_line(line)
    };
    match request {
        Ok(Request::Estop) => {
            let answer = worker::call(handler, Request::Estop)
                .unwrap_or_else(|| Response::error(INTERNAL_ERROR));
            log.answered(datagram.peer.as_ref(), &answer, Moment::now(clock));
            answer
        }
        Ok(other) => Response::error(format!(
            "the e-stop socket takes only {{\"cmd\":\"estop\"}}; send {} to the control socket",
            other.cmd()
        )),
        Err(e) => Response::error(e.to_string()),
    }
}
