//! The daemon opens no file a client names: a request naming a root-only file, a
//! symlink to one or a FIFO gets a refusal without a byte of the file and leaves the
//! daemon answering; a trajectory's samples are uploaded instead and built with the
//! checks of a configured file.

use std::io::{Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use ehs_socket::{Client, Request, Response};

/// Generous, for a busy machine: a guard against a hung test, not what is asserted.
const WAIT: Duration = Duration::from_secs(30);

/// ehsd on the sim backend with its socket in `dir`; killed on drop.
struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start(dir: &Path) -> Daemon {
    let config = format!(
        "[plant]\ndead_time_s = 0.1\n[bus]\nbackend = \"sim\"\n[safety]\nblack_box_dir = \"{}\"\n\
         [realtime]\non_gate_failure = \"degraded\"\nmax_consecutive_overruns = 1000\n\
         [daemon]\nsocket_path = \"{}\"\n",
        dir.join("blackbox").display(),
        dir.join("ehsd.sock").display(),
    );
    let path = dir.join("ehsd.toml");
    std::fs::write(&path, config).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_ehsd"))
        .arg("--config")
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("ehsd starts");
    let deadline = Instant::now() + WAIT;
    while !dir.join("ehsd.sock").exists() {
        assert!(Instant::now() < deadline, "ehsd did not open its socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    Daemon(child)
}

/// Sends one raw request line and returns the answer line.
fn raw(dir: &Path, line: &str) -> String {
    let mut stream = UnixStream::connect(dir.join("ehsd.sock")).unwrap();
    stream.set_read_timeout(Some(WAIT)).unwrap();
    stream.write_all(format!("{line}\n").as_bytes()).unwrap();
    let mut answer = Vec::new();
    let mut byte = [0u8; 1];
    while stream.read(&mut byte).expect("an answer") == 1 && byte[0] != b'\n' {
        answer.push(byte[0]);
    }
    String::from_utf8(answer).unwrap()
}

fn request(dir: &Path, req: &Request) -> Response {
    let mut client = Client::connect(dir.join("ehsd.sock")).unwrap();
    client.request(req).expect("answers").0
}

fn status_trajectory(dir: &Path) -> String {
    match request(dir, &Request::Status) {
        Response::Status(s) => s.trajectory,
        other => panic!("not a status: {other:?}"),
    }
}

#[test]
fn no_file_a_client_names_is_opened() {
    let dir = tempfile::tempdir().unwrap();
    let _daemon = start(dir.path());
    let secret = dir.path().join("secret.csv");
    std::fs::write(&secret, "SECRET-FIRST-LINE\n").unwrap();
    std::fs::set_permissions(&secret, std::fs::Permissions::from_mode(0o600)).unwrap();
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&secret, &link).unwrap();
    let fifo = dir.path().join("fifo.csv");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::S_IRWXU).unwrap();

    for file in [&secret, &link, &fifo] {
        let file = file.display();
        for line in [
            format!(r#"{{"cmd":"trajectory","name":"{file}"}}"#),
            format!(r#"{{"cmd":"start","trajectory":"{file}"}}"#),
        ] {
            let answer = raw(dir.path(), &line);
            assert!(
                answer.contains("ehsd opens no file a client names"),
                "{answer}"
            );
            assert!(!answer.contains("SECRET"), "{answer}");
        }
    }
    // Nothing waits on the FIFO: the daemon answers as before.
    assert_eq!(status_trajectory(dir.path()), "sine");
}

#[test]
fn an_uploaded_trajectory_is_checked_like_a_file_and_selected() {
    let dir = tempfile::tempdir().unwrap();
    let _daemon = start(dir.path());
    // 0 -> 0.35 rad in 0.1 s: beyond what [limits] allow (refused at its line, 3).
    let step = "time_s,angle_rad\n0,0\n1,0\n1.1,0.35\n3,0.35\n4,0.35\n";
    let upload = |name: &str, csv: &str| {
        request(
            dir.path(),
            &Request::UploadTrajectory {
                name: name.into(),
                csv: csv.into(),
                joint: None,
            },
        )
    };
    match upload("/home/op/step.csv", step) {
        Response::Error(e) => assert!(
            e.starts_with(
                "cannot build the uploaded trajectory: /home/op/step.csv:3: the path needs"
            ),
            "{e}"
        ),
        other => panic!("a path too fast for [limits] accepted: {other:?}"),
    }
    assert_eq!(status_trajectory(dir.path()), "sine");

    let slow = "time_s,angle_rad\n0,0\n2,0.1\n4,0.1\n";
    let answer = upload("/home/op/slow.csv", slow);
    assert_eq!(
        answer,
        Response::message("trajectory uploaded: selected for the next start")
    );
    assert_eq!(status_trajectory(dir.path()), "/home/op/slow.csv");
    let back = request(
        dir.path(),
        &Request::Trajectory {
            name: "excitation".into(),
            joint: None,
        },
    );
    assert!(back.is_ok(), "{back:?}");
    assert_eq!(status_trajectory(dir.path()), "excitation");
}
