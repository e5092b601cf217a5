//! Clients of another uid: this test binary run again, as `nobody`, on its helper test
//! below, which connects or serves as told and reports on its standard output. Only
//! root can start it ([`can_switch_uid`]); the tests that need it say when they are
//! skipped.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixDatagram, UnixListener, UnixStream};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};

/// The uid (and gid) the helper runs as.
pub const NOBODY: u32 = 65534;
/// The helper's task, in its environment.
const TASK: &str = "EHS_CTL_OTHER_UID_TASK";
/// What the helper prints once it has done its task (after the harness's own text, on
/// the same line).
const READY: &str = "other-uid helper: ready";
/// What the fake daemon answers to everything.
const FORGED: &str =
    "{\"ok\":true,\"schema_version\":4,\"message\":\"e-stop requested: valve de-energised\"}\n";

/// True if this process may start clients of another uid (it runs as root).
pub fn can_switch_uid() -> bool {
    let root = nix::unistd::geteuid().is_root();
    if !root {
        eprintln!("skipped: connecting as another uid needs root");
    }
    root
}

/// The helper, running as [`NOBODY`]; it ends when dropped.
pub struct Other {
    child: Child,
    stdout: BufReader<ChildStdout>,
}

impl Other {
    /// Starts the helper on `task`: `silent N PATH` opens N connections to PATH and
    /// holds them; `start N PATH` does too, sending `start` on each; `fake PATH` listens at PATH (and its e-stop socket) and answers
    /// everything with [`FORGED`]. Returns once it reports that it has.
    pub fn start(task: &str) -> Self {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--ignored", "--exact", "--nocapture", "--test-threads=1"])
            .arg("common::other_uid::other_uid_helper")
            .env(TASK, task)
            .uid(NOBODY)
            .gid(NOBODY)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("the helper starts");
        let stdout = BufReader::new(child.stdout.take().unwrap());
        let mut other = Self { child, stdout };
        other.await_ready();
        other
    }

    /// Reads the helper's output up to its [`READY`].
    fn await_ready(&mut self) {
        let mut line = String::new();
        while !line.contains(READY) {
            line.clear();
            let n = self.stdout.read_line(&mut line).unwrap();
            assert!(n > 0, "the helper ended without being ready");
        }
    }
}

impl Drop for Other {
    fn drop(&mut self) {
        // Closing its standard input ends it.
        drop(self.child.stdin.take());
        let _ = self.child.wait();
    }
}

/// Lets [`NOBODY`] reach the socket (and its e-stop socket) of a test server in `dir`.
pub fn open_to_all(dir: &Path, socket: &Path) {
    use std::os::unix::fs::PermissionsExt;
    let mode = |p: &Path, m| std::fs::set_permissions(p, std::fs::Permissions::from_mode(m));
    mode(dir, 0o755).unwrap();
    mode(socket, 0o666).unwrap();
    mode(&ehs_socket::estop_socket_path(socket), 0o666).unwrap();
}

#[test]
#[ignore = "a helper the tests run as another uid"]
fn other_uid_helper() {
    let Ok(task) = std::env::var(TASK) else {
        return;
    };
    let words: Vec<&str> = task.split(' ').collect();
    let mut held = Vec::new();
    match words[..] {
        [what @ ("silent" | "start"), n, path] => {
            for _ in 0..n.parse::<usize>().unwrap() {
                let mut stream = UnixStream::connect(path).unwrap();
                if what == "start" {
                    stream.write_all(b"{\"cmd\":\"start\"}\n").unwrap();
                }
                held.push(stream);
            }
        }
        ["fake", path] => fake(Path::new(path)),
        _ => panic!("unknown task {task:?}"),
    }
    println!("{READY}");
    std::io::stdout().flush().unwrap();
    // Held until the test closes our standard input.
    let _ = std::io::stdin().read_to_end(&mut Vec::new());
    drop(held);
}

/// A fake daemon at `path` forging every answer.
fn fake(path: &Path) {
    let listener = UnixListener::bind(path).unwrap();
    let estop = UnixDatagram::bind(ehs_socket::estop_socket_path(path)).unwrap();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let mut line = String::new();
            let _ = BufReader::new(&stream).read_line(&mut line);
            let _ = stream.write_all(FORGED.as_bytes());
        }
    });
    std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok((_, from)) = estop.recv_from(&mut buf) {
            let _ = estop.send_to_addr(FORGED.as_bytes(), &from);
        }
    });
}
