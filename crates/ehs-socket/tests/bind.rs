//! Binding the sockets: their mode and group, a missing directory, a stale socket
//! replaced, and everything else at the path refused without following it, saying
//! what is there and whose it is.

mod common;

use std::fs;
use std::os::unix::fs::{MetadataExt, PermissionsExt, symlink};
use std::os::unix::net::{UnixDatagram, UnixListener, UnixStream};
use std::sync::atomic::AtomicBool;
use std::thread;

use ehs_socket::{BindError, Request, Response, Server, estop_socket_path};

/// `uid N (name)` for this process's user, as the errors name owners.
fn me() -> String {
    let uid = nix::unistd::geteuid();
    let name = nix::unistd::User::from_uid(uid).unwrap().unwrap().name;
    format!("uid {uid} ({name})")
}

fn bind_error(result: Result<Server, BindError>) -> String {
    result.unwrap_err().to_string()
}

#[test]
fn socket_mode_is_0660_and_a_missing_directory_is_created() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run/ehsd/ehsd.sock");
    let server = Server::bind(&path, 0o660, None).unwrap();
    for socket in [path.clone(), estop_socket_path(&path)] {
        let meta = fs::symlink_metadata(&socket).unwrap();
        assert!(std::os::unix::fs::FileTypeExt::is_socket(&meta.file_type()));
        let mode = meta.permissions().mode();
        assert_eq!(
            mode & 0o7777,
            0o660,
            "mode {mode:o} of {}",
            socket.display()
        );
    }
    assert_eq!(server.path(), path);
    // Bound under a private name, linked into place: nothing else is left beside.
    let beside: Vec<_> = fs::read_dir(path.parent().unwrap()).unwrap().collect();
    assert_eq!(beside.len(), 2, "{beside:?}");
    drop(server);
    assert!(!path.exists());
    assert!(!estop_socket_path(&path).exists());
}

#[test]
fn a_stale_socket_is_replaced_but_a_live_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ehsd.sock");
    drop(UnixListener::bind(&path).unwrap());
    let refused = UnixStream::connect(&path).unwrap_err();
    assert_eq!(refused.kind(), std::io::ErrorKind::ConnectionRefused);
    let first = Server::bind(&path, 0o660, None).unwrap();

    assert_eq!(
        bind_error(Server::bind(&path, 0o660, None)),
        format!(
            "{} is a live socket owned by {}, listened on by pid {} of {}: not this daemon's; \
             refusing to replace it (stop that program, or give ehsd another socket path)",
            path.display(),
            me(),
            std::process::id(),
            me()
        )
    );
    // The refused bind must leave the live server's socket working.
    let shutdown = AtomicBool::new(false);
    thread::scope(|s| {
        s.spawn(|| first.serve(common::Fake::default(), &shutdown));
        let mut client = ehs_socket::Client::connect(&path).unwrap();
        let (answer, _) = client.request(&Request::Status).unwrap();
        assert!(matches!(answer, Response::Status(_)));
        shutdown.store(true, std::sync::atomic::Ordering::Release);
    });
}

#[test]
fn a_file_that_is_not_a_socket_is_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ehsd.sock");
    fs::write(&path, "precious").unwrap();
    assert_eq!(
        bind_error(Server::bind(&path, 0o660, None)),
        format!(
            "{} exists and is a regular file owned by {}, not a socket; refusing to remove it",
            path.display(),
            me()
        )
    );
    assert_eq!(fs::read_to_string(&path).unwrap(), "precious");
}

#[test]
fn an_impossible_directory_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("file");
    fs::write(&file, "").unwrap();
    let path = file.join("ehsd/ehsd.sock");
    assert_eq!(
        bind_error(Server::bind(&path, 0o660, None)),
        format!(
            "cannot create socket directory {}: Not a directory",
            file.join("ehsd").display()
        )
    );
}

#[test]
fn groups_are_resolved_by_name_and_unknown_ones_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ehsd.sock");
    assert_eq!(
        bind_error(Server::bind(
            &path,
            0o660,
            Some("no-such-group-ehsd".into())
        )),
        "unknown group \"no-such-group-ehsd\" for the socket"
    );
    assert!(!path.exists(), "a refused bind leaves no socket behind");

    let gid = nix::unistd::getegid();
    let group = nix::unistd::Group::from_gid(gid).unwrap().unwrap();
    let _server = Server::bind(&path, 0o660, Some(group.name)).unwrap();
    assert_eq!(fs::metadata(&path).unwrap().gid(), gid.as_raw());
}

#[test]
fn a_symbolic_link_at_the_path_is_never_followed() {
    let dir = tempfile::tempdir().unwrap();
    fs::set_permissions(dir.path(), fs::Permissions::from_mode(0o1777)).unwrap();
    let target = dir.path().join("shadow");
    fs::write(&target, "secret").unwrap();
    fs::set_permissions(&target, fs::Permissions::from_mode(0o600)).unwrap();
    let path = dir.path().join("ehsd.sock");
    symlink(&target, &path).unwrap();
    assert_eq!(
        bind_error(Server::bind(&path, 0o666, None)),
        format!(
            "{} is a symbolic link to {} owned by {}; refusing to follow or remove it",
            path.display(),
            target.display(),
            me()
        )
    );
    let mode = fs::metadata(&target).unwrap().permissions().mode();
    assert_eq!(mode & 0o7777, 0o600, "the link's target untouched");
    assert_eq!(fs::read_to_string(&target).unwrap(), "secret");
    assert!(
        fs::symlink_metadata(&path)
            .unwrap()
            .file_type()
            .is_symlink()
    );

    // The same at the e-stop socket's path: nothing is bound at either.
    fs::remove_file(&path).unwrap();
    symlink(&target, estop_socket_path(&path)).unwrap();
    assert!(bind_error(Server::bind(&path, 0o666, None)).contains("is a symbolic link to"));
    assert!(!path.exists(), "a refused bind leaves no socket behind");
}

#[test]
fn a_live_socket_of_another_program_at_the_estop_path_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ehsd.sock");
    let estop = estop_socket_path(&path);
    let _other = UnixDatagram::bind(&estop).unwrap();
    assert_eq!(
        bind_error(Server::bind(&path, 0o660, None)),
        format!(
            "{} is a live socket owned by {}, bound by a running process: not this daemon's; \
             refusing to replace it (stop that program, or give ehsd another socket path)",
            estop.display(),
            me()
        )
    );
    assert!(!path.exists());
    // A stale one (its program gone) is replaced.
    drop(_other);
    let server = Server::bind(&path, 0o660, None).unwrap();
    drop(server);
    // A listening stream socket where the datagram socket goes is live too.
    let _listener = UnixListener::bind(&estop).unwrap();
    let err = bind_error(Server::bind(&path, 0o660, None));
    assert!(err.contains("a live socket of another type"), "{err}");
}

#[test]
fn another_uids_listening_socket_is_named_with_its_owner() {
    if !common::other_uid::can_switch_uid() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    fs::set_permissions(dir.path(), fs::Permissions::from_mode(0o1777)).unwrap();
    let path = dir.path().join("ehsd.sock");
    let fake = common::other_uid::Other::start(&format!("fake {}", path.display()));
    let nobody = nix::unistd::User::from_uid(common::other_uid::NOBODY.into())
        .unwrap()
        .map_or(String::new(), |u| format!(" ({})", u.name));
    let err = bind_error(Server::bind(&path, 0o660, None));
    let owner = format!("uid {}{nobody}", common::other_uid::NOBODY);
    assert!(
        err.starts_with(&format!(
            "{} is a live socket owned by {owner}, listened on by pid ",
            path.display()
        )),
        "{err}"
    );
    assert!(
        err.contains(&format!(" of {owner}: not this daemon's")),
        "{err}"
    );
    drop(fake);
}
