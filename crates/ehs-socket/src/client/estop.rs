//! Sending an e-stop: as a datagram to the e-stop socket, which nothing on the control
//! socket can crowd out; on the control socket itself only when there is no e-stop
//! socket (an ehsd from before it had one), connecting again and resending when the
//! daemon closes the connection before answering (an e-stop is idempotent). Either
//! way the answer counts only from a daemon the client trusts ([`super::trust`]).

use std::io::{self, IoSliceMut};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::thread;
use std::time::{Duration, Instant};

use nix::errno::Errno;
use nix::sys::socket::{
    ControlMessageOwned, MsgFlags, UnixCredentials, recvmsg, send, setsockopt, sockopt::PassCred,
};

use super::{
    Client, ClientError, MAX_RESPONSE_BYTES, REPLY_TIMEOUT, parse_response, request_line, trust,
};
use crate::{Peer, Request, Response};

/// Pause before connecting again when the daemon closed the control connection before
/// answering an e-stop.
const RESEND_PAUSE: Duration = Duration::from_millis(10);

/// Sends an `estop` to the daemon of the control socket `socket` and returns its
/// answer with the raw line: through the e-stop socket
/// ([`crate::estop_socket_path`]), or, if there is none, the control socket.
pub fn send_estop(socket: &Path) -> Result<(Response, String), ClientError> {
    let path = crate::estop_socket_path(socket);
    match datagram(&path) {
        Err(ClientError::Connect { cause, .. }) if cause.kind() == io::ErrorKind::NotFound => {
            on_the_control_socket(socket)
        }
        answered => answered,
    }
}

/// One datagram to the e-stop socket at `path`, and its answer.
fn datagram(path: &Path) -> Result<(Response, String), ClientError> {
    let io_error = |e: Errno| ClientError::Io(e.into());
    let socket = UnixDatagram::unbound().map_err(ClientError::Io)?;
    // Credentials on what is received; it also gets the socket an address of its own
    // (abstract, the kernel's choice) for the answer to come back to. Connected, it
    // takes datagrams from the daemon's socket only.
    setsockopt(&socket, PassCred, &true).map_err(io_error)?;
    socket.connect(path).map_err(|cause| ClientError::Connect {
        path: path.to_path_buf(),
        cause,
    })?;
    socket
        .set_write_timeout(Some(REPLY_TIMEOUT))
        .map_err(ClientError::Io)?;
    let deadline = Instant::now() + REPLY_TIMEOUT;
    let line = request_line(&Request::Estop)?;
    send(socket.as_raw_fd(), &line, MsgFlags::MSG_NOSIGNAL).map_err(io_error)?;
    let (reply, peer) = receive(&socket, deadline)?;
    trust::check(path, &peer)?;
    let text =
        String::from_utf8(reply).map_err(|_| ClientError::Invalid("not valid UTF-8".into()))?;
    let text = text.strip_suffix('\n').unwrap_or(&text);
    Ok((parse_response(text)?, text.to_owned()))
}

/// The next datagram from the daemon, with its sender's credentials.
fn receive(socket: &UnixDatagram, deadline: Instant) -> Result<(Vec<u8>, Peer), ClientError> {
    let mut buf = vec![0u8; MAX_RESPONSE_BYTES + 1];
    let mut cmsg = nix::cmsg_space!(UnixCredentials);
    loop {
        let now = Instant::now();
        if now >= deadline {
            return Err(ClientError::TimedOut(REPLY_TIMEOUT));
        }
        let wait = (deadline - now).max(Duration::from_millis(1));
        socket
            .set_read_timeout(Some(wait))
            .map_err(ClientError::Io)?;
        let mut iov = [IoSliceMut::new(&mut buf)];
        let flags = MsgFlags::MSG_CMSG_CLOEXEC;
        let msg = match recvmsg::<()>(socket.as_raw_fd(), &mut iov, Some(&mut cmsg), flags) {
            Ok(msg) => msg,
            Err(Errno::EAGAIN | Errno::EINTR) => continue,
            Err(Errno::ECONNRESET | Errno::ECONNREFUSED) => return Err(ClientError::Closed),
            Err(e) => return Err(ClientError::Io(e.into())),
        };
        if msg.flags.contains(MsgFlags::MSG_TRUNC) || msg.bytes > MAX_RESPONSE_BYTES {
            return Err(ClientError::Invalid(format!(
                "line longer than {MAX_RESPONSE_BYTES} bytes"
            )));
        }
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
        let bytes = msg.bytes;
        let Some(peer) = peer else {
            return Err(ClientError::Invalid(
                "an answer without its sender's credentials".into(),
            ));
        };
        return Ok((buf[..bytes].to_vec(), peer));
    }
}

/// An `estop` line on the control socket, sent again on a new connection while the
/// daemon closes the connection before answering, for up to [`REPLY_TIMEOUT`].
fn on_the_control_socket(socket: &Path) -> Result<(Response, String), ClientError> {
    let deadline = Instant::now() + REPLY_TIMEOUT;
    loop {
        let mut client = Client::connect(socket)?;
        match client.request(&Request::Estop) {
            Err(ClientError::Closed | ClientError::Io(_)) if Instant::now() < deadline => {
                thread::sleep(RESEND_PAUSE);
            }
            answered => return answered,
        }
    }
}
