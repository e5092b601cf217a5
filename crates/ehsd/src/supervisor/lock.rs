//! One daemon per control socket and per output file: an exclusive lock on
//! `SOCKET.lock`, then one on `.FILE.lock` beside each file the run writes under a fixed
//! name (the telemetry CSV, the MCAP recording or its `{start}` pattern), all taken
//! before the daemon touches any other file, so that a second instance is refused before
//! it could truncate the first one's telemetry, record over its recording or take its
//! socket. (Black boxes need none: each is created new, `O_EXCL`, under a unique name.)
//!
//! The lock file is the daemon's own: created 0600 (no other user can open it, so none
//! can hold the lock and block every start), never through a symbolic link, and refused
//! if another user owns it.

use std::fs::{File, OpenOptions};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nix::errno::Errno;
use nix::fcntl::{Flock, FlockArg};

/// The locks, held until dropped (and by the kernel until the process ends).
pub struct InstanceLock {
    _locks: Vec<Flock<File>>,
}

/// A file the run writes, and the setting that names it, for [`InstanceLock::take`].
#[derive(Clone, Copy, Debug)]
pub struct Output<'a> {
    /// The file (or its `{start}` pattern).
    pub path: &'a Path,
    /// The setting, e.g. `[telemetry] csv_path`.
    pub setting: &'static str,
}

/// The lock file of the daemon with the control socket `socket`.
pub fn lock_path(socket: &Path) -> PathBuf {
    let mut name = socket.as_os_str().to_owned();
    name.push(".lock");
    PathBuf::from(name)
}

/// The lock file of the output file `path`: `.NAME.lock` beside it (hidden, so that it
/// stands out of the way of the run files, and of any pattern of them).
pub fn output_lock_path(path: &Path) -> PathBuf {
    let mut name = std::ffi::OsString::from(".");
    name.push(path.file_name().unwrap_or(path.as_os_str()));
    name.push(".lock");
    path.with_file_name(name)
}

impl InstanceLock {
    /// Takes the lock of `socket`, then those of `outputs`, or says which daemon holds
    /// one.
    pub fn take(socket: &Path, outputs: &[Output<'_>]) -> Result<Self> {
        let mut locks = vec![lock(&lock_path(socket), || {
            format!(
                "another ehsd runs with the control socket {}",
                socket.display()
            )
        })?];
        for output in outputs {
            match std::fs::symlink_metadata(output.path) {
                Ok(m) if m.file_type().is_symlink() => bail!(
                    "{} {} is a symbolic link: refused (ehsd writes its files only where \
                     they are, never through a link)",
                    output.setting,
                    output.path.display()
                ),
                // A device or a pipe: nothing of anyone's to truncate, and no place for
                // a lock file beside it.
                Ok(m) if !m.is_file() => continue,
                _ => {}
            }
            locks.push(lock(&output_lock_path(output.path), || {
                format!(
                    "another ehsd writes {} ({})",
                    output.path.display(),
                    output.setting
                )
            })?);
        }
        Ok(Self { _locks: locks })
    }
}

/// Locks the file at `path` (created 0600 if need be); `holder` says who holds it when
/// it is taken.
fn lock(path: &Path, holder: impl FnOnce() -> String) -> Result<Flock<File>> {
    let file = open_own(path)?;
    match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
        Ok(lock) => Ok(lock),
        Err((_, Errno::EWOULDBLOCK)) => bail!(
            "{} (it holds {}): refused before touching any of its files",
            holder(),
            path.display()
        ),
        Err((_, e)) => Err(e).with_context(|| format!("cannot lock {}", path.display())),
    }
}

/// Opens (or creates, 0600) the lock file at `path`: not through a symbolic link, only
/// if this process's user owns it, and made 0600 if an older daemon left it readable.
fn open_own(path: &Path) -> Result<File> {
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o600)
        .custom_flags(libc_flags())
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(code) if code == Errno::ELOOP as i32 => anyhow::anyhow!(
                "the lock file {} is a symbolic link: refused (remove it)",
                path.display()
            ),
            _ => anyhow::Error::new(e)
                .context(format!("cannot open the lock file {}", path.display())),
        })?;
    let meta = file
        .metadata()
        .with_context(|| format!("cannot read the lock file {}", path.display()))?;
    let me = nix::unistd::geteuid().as_raw();
    if meta.uid() != me {
        bail!(
            "the lock file {} belongs to uid {}, not to this daemon's uid {me}: refused \
             (another user could hold it and block every start; remove it)",
            path.display(),
            meta.uid()
        );
    }
    if meta.permissions().mode() & 0o077 != 0 {
        file.set_permissions(std::fs::Permissions::from_mode(0o600))
            .with_context(|| format!("cannot make the lock file {} 0600", path.display()))?;
    }
    Ok(file)
}

/// `O_NOFOLLOW | O_CLOEXEC`: the lock file is never reached through a link, nor inherited.
fn libc_flags() -> i32 {
    (nix::fcntl::OFlag::O_NOFOLLOW | nix::fcntl::OFlag::O_CLOEXEC).bits()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_socket_is_refused_until_the_first_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let socket = dir.path().join("ehsd.sock");
        let first = InstanceLock::take(&socket, &[]).unwrap();
        let e = InstanceLock::take(&socket, &[]).err().expect("refused");
        assert!(format!("{e:#}").contains("another ehsd runs"), "{e:#}");
        drop(first);
        assert!(InstanceLock::take(&socket, &[]).is_ok());
    }

    #[test]
    fn a_second_daemon_writing_the_same_csv_is_refused_whatever_its_socket() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("t.csv");
        let outputs = [Output {
            path: &csv,
            setting: "[telemetry] csv_path",
        }];
        let _first = InstanceLock::take(&dir.path().join("a.sock"), &outputs).unwrap();
        let e = InstanceLock::take(&dir.path().join("b.sock"), &outputs)
            .err()
            .expect("refused");
        let text = format!("{e:#}");
        assert!(
            text.contains("another ehsd writes") && text.contains("[telemetry] csv_path"),
            "{text}"
        );
        // Its own socket's lock went with the refusal.
        assert!(InstanceLock::take(&dir.path().join("b.sock"), &[]).is_ok());
    }

    #[test]
    fn an_output_through_a_symbolic_link_is_refused_a_device_needs_no_lock() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("t.csv");
        std::os::unix::fs::symlink("/etc/passwd", &link).unwrap();
        let setting = "[telemetry] csv_path";
        let socket = dir.path().join("a.sock");
        let e = InstanceLock::take(
            &socket,
            &[Output {
                path: &link,
                setting,
            }],
        )
        .err()
        .expect("refused");
        assert!(format!("{e:#}").contains("symbolic link"), "{e:#}");
        let null = Path::new("/dev/null");
        assert!(
            InstanceLock::take(
                &socket,
                &[Output {
                    path: null,
                    setting
                }]
            )
            .is_ok()
        );
        assert!(!Path::new("/dev/null.lock").exists());
    }

    #[test]
    fn the_lock_file_is_0600_and_an_older_readable_one_is_made_so() {
        let dir = tempfile::tempdir().unwrap();
        let socket = dir.path().join("ehsd.sock");
        let mode = || {
            std::fs::metadata(lock_path(&socket))
                .unwrap()
                .permissions()
                .mode()
                & 0o777
        };
        drop(InstanceLock::take(&socket, &[]).unwrap());
        assert_eq!(mode(), 0o600);
        std::fs::set_permissions(lock_path(&socket), std::fs::Permissions::from_mode(0o644))
            .unwrap();
        drop(InstanceLock::take(&socket, &[]).unwrap());
        assert_eq!(mode(), 0o600);
    }

    #[test]
    fn a_symbolic_link_at_the_lock_path_is_refused_and_its_target_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let socket = dir.path().join("ehsd.sock");
        let target = dir.path().join("precious");
        std::fs::write(&target, "keep").unwrap();
        std::os::unix::fs::symlink(&target, lock_path(&socket)).unwrap();
        let e = InstanceLock::take(&socket, &[]).err().expect("refused");
        assert!(format!("{e:#}").contains("symbolic link"), "{e:#}");
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep");
    }
}
