//! Setting the sockets up: the control socket and, beside it, the e-stop socket
//! ([`crate::estop_socket_path`]); their directory, stale files left by a dead daemon,
//! their mode and group ([`super::place`]); and removing them again.

use std::fs;
use std::io;
use std::os::unix::net::{UnixDatagram, UnixListener};
use std::path::{Path, PathBuf};

use nix::errno::Errno;
use nix::sys::socket::{SockType, setsockopt, sockopt::PassCred};
use nix::unistd::Group;

use super::place::{self, Placed};
use crate::io::describe;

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
    #[error(
        "{} exists and is {what} owned by {owner}, not a socket; refusing to remove it",
        path.display()
    )]
    NotASocket {
        /// The socket path.
        path: PathBuf,
        /// What it is, e.g. "a regular file".
        what: &'static str,
        /// Its owner, e.g. `uid 1001 (alice)`.
        owner: String,
    },
    /// A symbolic link is at the path: never followed (it could point anywhere).
    #[error(
        "{} is a symbolic link to {target} owned by {owner}; refusing to follow or remove it",
        path.display()
    )]
    Symlink {
        /// The socket path.
        path: PathBuf,
        /// Where it points.
        target: String,
        /// Its owner.
        owner: String,
    },
    /// A live socket that is not this server's is at the path (another ehsd, or
    /// another program).
    #[error(
        "{} is a live socket owned by {owner}, {server}: not this daemon's; refusing to \
         replace it (stop that program, or give ehsd another socket path)",
        path.display()
    )]
    InUse {
        /// The socket path.
        path: PathBuf,
        /// The socket file's owner.
        owner: String,
        /// Who serves it, e.g. `listened on by pid 4242 of uid 1001 (alice)`.
        server: String,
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

/// The bound sockets, and their files (removed on drop if they are still ours).
#[derive(Debug)]
pub(crate) struct Bound {
    pub(crate) listener: UnixListener,
    /// The e-stop socket, receiving its senders' credentials.
    pub(crate) estop: UnixDatagram,
    pub(crate) path: PathBuf,
    _files: [Placed; 2],
}

impl Bound {
    /// Binds `path` and its e-stop socket with `mode` and `group` (see
    /// [`super::Server::bind`]).
    pub(crate) fn new(path: &Path, mode: u32, group: Option<String>) -> Result<Self, BindError> {
        let path = path.to_path_buf();
        let estop_path = crate::estop_socket_path(&path);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
            && !dir.is_dir()
        {
            fs::create_dir_all(dir).map_err(|cause| BindError::CreateDir {
                dir: dir.to_path_buf(),
                cause,
            })?;
        }
        let gid = match &group {
            None => None,
            Some(name) => match Group::from_name(name) {
                Ok(Some(g)) => Some((g.gid, name.as_str())),
                Ok(None) => {
                    return Err(BindError::UnknownGroup {
                        group: name.clone(),
                    });
                }
                Err(cause) => {
                    return Err(BindError::GroupLookup {
                        group: name.clone(),
                        cause,
                    });
                }
            },
        };
        place::clear(&path, SockType::Stream)?;
        place::clear(&estop_path, SockType::Datagram)?;
        let (listener, file) = place::place(&path, mode, gid, |inner| UnixListener::bind(inner))?;
        let (estop, estop_file) = place::place(&estop_path, mode, gid, |inner| {
            let socket = UnixDatagram::bind(inner)?;
            setsockopt(&socket, PassCred, &true)?;
            Ok(socket)
        })?;
        let nonblocking = |cause| BindError::Bind {
            path: path.clone(),
            cause,
        };
        listener.set_nonblocking(true).map_err(nonblocking)?;
        estop.set_nonblocking(true).map_err(nonblocking)?;
        Ok(Self {
            listener,
            estop,
            path,
            _files: [file, estop_file],
        })
    }
}
