//! Whether the process serving a socket may speak for ehsd: the kernel's word on who it
//! is (`SO_PEERCRED` of a connection, the credentials on a datagram) against who could
//! have put the socket at its path. Trusted are root, the client's own user (a daemon
//! it runs itself), and the owner of a socket file that nobody else could have put
//! there: every directory on the way to it (and to each symbolic link on the path)
//! belongs to root or to that owner and is writable by no one else. `/run/ehsd` (the
//! daemon's, mode 0750) passes; a socket in `/tmp`, or in a directory its group may
//! write, is trusted only from root or the client's own user.

use std::collections::BTreeSet;
use std::fs;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Component, Path, PathBuf};

use nix::unistd::geteuid;

use super::ClientError;
use crate::Peer;

/// Symbolic links followed on the way before giving up (the kernel's own limit).
const MAX_LINKS: usize = 40;

/// Ok if `peer`, serving the socket at `path`, is trusted to be ehsd.
pub(crate) fn check(path: &Path, peer: &Peer) -> Result<(), ClientError> {
    if peer.uid == 0 || peer.uid == geteuid().as_raw() {
        return Ok(());
    }
    let reason = match placed_by(path) {
        Ok(owner) if owner == peer.uid => return Ok(()),
        Ok(owner) => format!("the socket file belongs to uid {owner}"),
        Err(reason) => reason,
    };
    Err(ClientError::Untrusted {
        path: path.to_path_buf(),
        peer: *peer,
        reason,
    })
}

/// The owner of the socket file at `path`, if only root or that owner could have put
/// it there; otherwise why not.
fn placed_by(path: &Path) -> Result<u32, String> {
    let real = fs::canonicalize(path).map_err(|e| cannot(path, &e))?;
    let owner = fs::metadata(&real).map_err(|e| cannot(&real, &e))?.uid();
    for dir in dirs_on(path, &real).map_err(|e| cannot(path, &e))? {
        if let Some(why) = unsafe_dir(&dir, owner)? {
            return Err(why);
        }
    }
    Ok(owner)
}

fn cannot(what: &Path, e: &std::io::Error) -> String {
    format!(
        "cannot check {}: {}",
        what.display(),
        crate::io::describe(e)
    )
}

/// The directories whose writers could have put something at `path` (which resolves
/// to `real`): those on the way to `real` and to each symbolic link on `path`, the
/// deepest first.
fn dirs_on(path: &Path, real: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut dirs: BTreeSet<PathBuf> = real.ancestors().skip(1).map(Path::to_path_buf).collect();
    for link in links_on(path)? {
        let parent = fs::canonicalize(link.parent().unwrap_or(Path::new("/")))?;
        dirs.extend(parent.ancestors().map(Path::to_path_buf));
    }
    Ok(dirs.into_iter().rev().collect())
}

/// Why someone other than root or `owner` could write in `dir`, if they could.
fn unsafe_dir(dir: &Path, owner: u32) -> Result<Option<String>, String> {
    let meta = fs::metadata(dir).map_err(|e| cannot(dir, &e))?;
    let mode = meta.permissions().mode() & 0o7777;
    Ok(if meta.uid() != 0 && meta.uid() != owner {
        Some(format!(
            "the socket file belongs to uid {owner} but {} to uid {}",
            dir.display(),
            meta.uid()
        ))
    } else if mode & 0o022 != 0 {
        Some(format!(
            "{} is writable by others (mode {mode:o})",
            dir.display()
        ))
    } else {
        None
    })
}

/// The symbolic links met resolving `path`, each as the path it was found at.
fn links_on(path: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut pending: Vec<PathBuf> = vec![std::path::absolute(path)?];
    let mut links = Vec::new();
    while let Some(current) = pending.pop() {
        let mut prefix = PathBuf::new();
        let mut components = current.components();
        for component in components.by_ref() {
            prefix.push(component);
            if matches!(component, Component::RootDir | Component::CurDir) {
                continue;
            }
            let Ok(meta) = fs::symlink_metadata(&prefix) else {
                break;
            };
            if meta.file_type().is_symlink() {
                if links.len() == MAX_LINKS {
                    return Err(std::io::Error::from_raw_os_error(nix::libc::ELOOP));
                }
                let target = fs::read_link(&prefix)?;
                let base = prefix.parent().unwrap_or(Path::new("/"));
                let mut resolved = base.join(target);
                resolved.extend(components);
                links.push(prefix);
                pending.push(resolved);
                break;
            }
        }
    }
    Ok(links)
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::symlink;

    use super::*;

    fn mode(path: &Path, mode: u32) {
        fs::set_permissions(path, fs::Permissions::from_mode(mode)).unwrap();
    }

    #[test]
    fn a_directory_others_may_write_in_or_that_is_someone_elses_is_unsafe() {
        let dir = tempfile::tempdir().unwrap();
        let me = geteuid().as_raw();
        mode(dir.path(), 0o700);
        assert_eq!(unsafe_dir(dir.path(), me), Ok(None));
        mode(dir.path(), 0o750);
        assert_eq!(unsafe_dir(dir.path(), me), Ok(None));
        for bits in [0o770, 0o757, 0o1777] {
            mode(dir.path(), bits);
            let why = format!(
                "{} is writable by others (mode {bits:o})",
                dir.path().display()
            );
            assert_eq!(unsafe_dir(dir.path(), me), Ok(Some(why)));
        }
        mode(dir.path(), 0o755);
        // As root, the directory can be given away: it is then unsafe for any other
        // owner of a socket in it.
        if nix::unistd::chown(dir.path(), Some(nix::unistd::Uid::from_raw(65534)), None).is_ok() {
            assert_eq!(unsafe_dir(dir.path(), 65534), Ok(None));
            let why = format!(
                "the socket file belongs to uid 1000 but {} to uid 65534",
                dir.path().display()
            );
            assert_eq!(unsafe_dir(dir.path(), 1000), Ok(Some(why)));
        }
    }

    #[test]
    fn a_symbolic_link_on_the_way_is_followed_and_its_directory_checked() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real");
        let open = dir.path().join("open");
        fs::create_dir(&real).unwrap();
        fs::create_dir(&open).unwrap();
        mode(&open, 0o777);
        fs::write(real.join("ehsd.sock"), "").unwrap();
        symlink(&real, open.join("run")).unwrap();
        let path = open.join("run/ehsd.sock");
        assert_eq!(links_on(&path).unwrap(), [open.join("run")]);
        let dirs = dirs_on(&path, &fs::canonicalize(&path).unwrap()).unwrap();
        let (real, open) = (
            fs::canonicalize(&real).unwrap(),
            fs::canonicalize(&open).unwrap(),
        );
        assert_eq!(dirs[..2], [real.clone(), open.clone()], "the deepest first");
        assert!(dirs.contains(&PathBuf::from("/")));
        let why = placed_by(&path).unwrap_err();
        assert_eq!(
            why,
            format!("{} is writable by others (mode 777)", open.display())
        );
        symlink("ehsd.sock", real.join("again.sock")).unwrap();
        let links = links_on(&open.join("run/again.sock")).unwrap();
        assert_eq!(links, [open.join("run"), real.join("again.sock")]);
    }

    #[test]
    fn root_and_the_clients_own_user_are_trusted_anywhere() {
        let dir = tempfile::tempdir().unwrap();
        mode(dir.path(), 0o777);
        let path = dir.path().join("ehsd.sock");
        fs::write(&path, "").unwrap();
        let me = geteuid().as_raw();
        for uid in [0, me] {
            check(
                &path,
                &Peer {
                    uid,
                    gid: 0,
                    pid: 1,
                },
            )
            .unwrap();
        }
        let stranger = Peer {
            uid: me.wrapping_add(4242).max(1),
            gid: 0,
            pid: 77,
        };
        let err = check(&path, &stranger).unwrap_err().to_string();
        assert!(
            err.contains(&format!("uid {} (pid 77)", stranger.uid)),
            "{err}"
        );
        assert!(err.contains("writable by others (mode 777)"), "{err}");
    }
}
