//! Setting the socket up: its directory, a stale file left by a dead daemon, its mode
//! and group; and removing it again.

use std::fs;
use std::io;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::os::unix::net::UnixListener;
use std::path::{Path, PathBuf};

use nix::errno::Errno;
use nix::sys::socket::{AddressFamily, SockFlag, SockType, UnixAddr, connect, socket};
use nix::unistd::{Group, chown};
use tracing::warn;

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

/// The bound socket file: the listener, and the file's identity so that only our own
/// file is removed on drop.
#[derive(Debug)]
pub(crate) struct Bound {
    pub(crate) listener: UnixListener,
    pub(crate) path: PathBuf,
    /// Device and inode of the socket file.
    file_id: (u64, u64),
}

impl Bound {
    /// Binds `path` with `mode` and `group` (see [`super::Server::bind`]).
    pub(crate) fn new(path: &Path, mode: u32, group: Option<String>) -> Result<Self, BindError> {
        let path = path.to_path_buf();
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
        // From here on, dropping `bound` on an error removes the socket file.
        let bound = Self {
            listener,
            file_id: (meta.dev(), meta.ino()),
            path,
        };
        fs::set_permissions(&bound.path, fs::Permissions::from_mode(mode)).map_err(|cause| {
            BindError::Mode {
                path: bound.path.clone(),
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
            chown(&bound.path, None, Some(gid)).map_err(|cause| BindError::Group {
                path: bound.path.clone(),
                group,
                cause,
            })?;
        }
        bound
            .listener
            .set_nonblocking(true)
            .map_err(|cause| BindError::Bind {
                path: bound.path.clone(),
                cause,
            })?;
        Ok(bound)
    }
}

impl Drop for Bound {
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
