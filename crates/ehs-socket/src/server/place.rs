//! Putting a socket file at its path without trusting the directory: what is at the
//! path is looked at without following it (a stale socket is replaced, anything else
//! refused, saying what it is and whose); the new socket is bound and given its mode
//! and group inside a private directory beside the path, then hard-linked into place,
//! which neither follows nor replaces whatever another user may have put there since.

use std::fs;
use std::io;
use std::os::fd::AsRawFd;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use nix::errno::Errno;
use nix::sys::socket::{
    AddressFamily, SockFlag, SockType, UnixAddr, connect, getsockopt, socket,
    sockopt::PeerCredentials,
};
use nix::unistd::{Gid, Uid, User, chown, mkdtemp};
use tracing::warn;

use super::bind::BindError;
use crate::io::describe;

/// A socket file this server put at `path`, removed on drop if it is still the one.
#[derive(Debug)]
pub(crate) struct Placed {
    pub(crate) path: PathBuf,
    /// Device and inode of the file.
    id: (u64, u64),
}

impl Drop for Placed {
    fn drop(&mut self) {
        let ours = fs::symlink_metadata(&self.path).is_ok_and(|m| (m.dev(), m.ino()) == self.id);
        if ours && let Err(e) = fs::remove_file(&self.path) {
            warn!("cannot remove {}: {}", self.path.display(), describe(&e));
        }
    }
}

/// The socket's group: its id and name (for messages).
pub(crate) type Group<'a> = Option<(Gid, &'a str)>;

/// Binds a socket with `bind` at a private name, gives it `mode` and `group`, and
/// links it to `path` (which must be free: see [`clear`]).
pub(crate) fn place<T>(
    path: &Path,
    mode: u32,
    group: Group<'_>,
    bind: impl FnOnce(&Path) -> io::Result<T>,
) -> Result<(T, Placed), BindError> {
    let bind_error = |cause| BindError::Bind {
        path: path.to_path_buf(),
        cause,
    };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    let template = dir.unwrap_or(Path::new(".")).join(".ehsd-XXXXXX");
    let private = mkdtemp(&template).map_err(|e| bind_error(e.into()))?;
    let inner = private.join("s");
    let placed = bind_inside(path, &inner, mode, group, bind);
    let _ = fs::remove_file(&inner);
    if let Err(e) = fs::remove_dir(&private) {
        warn!("cannot remove {}: {}", private.display(), describe(&e));
    }
    placed
}

/// [`place`] once its private directory exists.
fn bind_inside<T>(
    path: &Path,
    inner: &Path,
    mode: u32,
    group: Group<'_>,
    bind: impl FnOnce(&Path) -> io::Result<T>,
) -> Result<(T, Placed), BindError> {
    let bind_error = |cause| BindError::Bind {
        path: path.to_path_buf(),
        cause,
    };
    let socket = bind(inner).map_err(bind_error)?;
    fs::set_permissions(inner, fs::Permissions::from_mode(mode)).map_err(|cause| {
        BindError::Mode {
            path: path.to_path_buf(),
            mode,
            cause,
        }
    })?;
    if let Some((gid, name)) = group {
        chown(inner, None, Some(gid)).map_err(|cause| BindError::Group {
            path: path.to_path_buf(),
            group: name.to_owned(),
            cause,
        })?;
    }
    let meta = fs::symlink_metadata(inner).map_err(bind_error)?;
    // link(2) never follows a symbolic link at `path` and never replaces anything.
    fs::hard_link(inner, path).map_err(bind_error)?;
    let placed = Placed {
        path: path.to_path_buf(),
        id: (meta.dev(), meta.ino()),
    };
    Ok((socket, placed))
}

/// Makes `path` free for a new socket of type `kind`: nothing there, or a stale socket
/// (nothing bound to it), which is removed. Anything else is refused, never followed.
pub(crate) fn clear(path: &Path, kind: SockType) -> Result<(), BindError> {
    let stale = |cause| BindError::Stale {
        path: path.to_path_buf(),
        cause,
    };
    let meta = match fs::symlink_metadata(path) {
        Ok(meta) => meta,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(stale(e)),
    };
    let owner = owner(meta.uid());
    let file_type = meta.file_type();
    if file_type.is_symlink() {
        let target = fs::read_link(path).map_or_else(|e| describe(&e), |t| t.display().to_string());
        return Err(BindError::Symlink {
            path: path.to_path_buf(),
            target,
            owner,
        });
    }
    if !file_type.is_socket() {
        let what = if file_type.is_dir() {
            "a directory"
        } else if file_type.is_file() {
            "a regular file"
        } else {
            "a special file"
        };
        return Err(BindError::NotASocket {
            path: path.to_path_buf(),
            what,
            owner,
        });
    }
    match probe(path, kind).map_err(stale)? {
        Probe::Stale => fs::remove_file(path).map_err(stale),
        Probe::Live(server) => Err(BindError::InUse {
            path: path.to_path_buf(),
            owner,
            server,
        }),
    }
}

/// What a connect to a socket file found.
enum Probe {
    /// Nothing is bound to it.
    Stale,
    /// A live socket: who serves it, as far as the kernel says.
    Live(String),
}

/// Probes with a non-blocking connect, which cannot hang on a stuck server.
fn probe(path: &Path, kind: SockType) -> io::Result<Probe> {
    let fd = socket(
        AddressFamily::Unix,
        kind,
        SockFlag::SOCK_NONBLOCK | SockFlag::SOCK_CLOEXEC,
        None,
    )?;
    let addr = UnixAddr::new(path)?;
    let served = match connect(fd.as_raw_fd(), &addr) {
        Ok(()) | Err(Errno::EINPROGRESS) if kind == SockType::Stream => {
            match getsockopt(&fd, PeerCredentials) {
                Ok(cred) => format!("listened on by pid {} of {}", cred.pid(), owner(cred.uid())),
                Err(e) => format!("listened on by a process the kernel does not name ({e})"),
            }
        }
        Ok(()) => "bound by a running process".to_owned(),
        Err(Errno::EAGAIN) => "listened on by a process that accepts no connections".to_owned(),
        Err(Errno::EPROTOTYPE) => "a live socket of another type".to_owned(),
        Err(Errno::ECONNREFUSED) => return Ok(Probe::Stale),
        Err(e) => return Err(e.into()),
    };
    Ok(Probe::Live(served))
}

/// `uid 1001 (alice)`, or `uid 1001` for a uid without an account.
pub(crate) fn owner(uid: u32) -> String {
    match User::from_uid(Uid::from_raw(uid)) {
        Ok(Some(user)) => format!("uid {uid} ({})", user.name),
        _ => format!("uid {uid}"),
    }
}
