//! One daemon per control socket: an exclusive lock on `SOCKET.lock`, taken before the
//! daemon touches any other file, so that a second instance is refused before it could
//! truncate the first one's telemetry or take its socket.

use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nix::errno::Errno;
use nix::fcntl::{Flock, FlockArg};

/// The lock, held until dropped (and by the kernel until the process ends).
pub struct InstanceLock {
    _lock: Flock<File>,
}

/// The lock file of the daemon with the control socket `socket`.
pub fn lock_path(socket: &Path) -> PathBuf {
    let mut name = socket.as_os_str().to_owned();
    name.push(".lock");
    PathBuf::from(name)
}

impl InstanceLock {
    /// Takes the lock of `socket`, or says which daemon holds it.
    pub fn take(socket: &Path) -> Result<Self> {
        let path = lock_path(socket);
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open the lock file {}", path.display()))?;
        match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(lock) => Ok(Self { _lock: lock }),
            Err((_, Errno::EWOULDBLOCK)) => bail!(
                "another ehsd runs with the control socket {} (it holds {}): refused before \
                 touching any of its files",
                socket.display(),
                path.display()
            ),
            Err((_, e)) => Err(e).with_context(|| format!("cannot lock {}", path.display())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_socket_is_refused_until_the_first_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let socket = dir.path().join("ehsd.sock");
        let first = InstanceLock::take(&socket).unwrap();
        let e = InstanceLock::take(&socket).err().expect("refused");
        assert!(format!("{e:#}").contains("another ehsd runs"), "{e:#}");
        drop(first);
        assert!(InstanceLock::take(&socket).is_ok());
    }
}
