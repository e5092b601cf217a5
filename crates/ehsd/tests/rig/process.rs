//! The `ehsd` binary as a process for the end-to-end tests: started on a config, driven
//! through its control socket, stopped by a signal. Waits are generous (a busy machine
//! is slow): what the tests assert is that the daemon gets there, not how fast.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use ehs_socket::{Client, Request, Response, Status};

/// How long a test waits for the daemon to reach a state.
pub const WAIT: Duration = Duration::from_secs(30);

/// The repository's `config/FILE`.
pub fn shipped(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config")
        .join(file)
}

/// `ehsd --config CONFIG ARGS...`, logging at info to a pipe (not the journal).
pub fn ehsd(config: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ehsd"));
    c.arg("--config")
        .arg(config)
        .args(args)
        .env_remove("JOURNAL_STREAM")
        .env("RUST_LOG", "info");
    c
}

/// The daemon's status over its socket, if it answers.
pub fn status(socket: &Path) -> Option<Status> {
    let mut client = Client::connect(socket).ok()?;
    match client.request(&Request::Status).ok()?.0 {
        Response::Status(s) => Some(*s),
        _ => None,
    }
}

/// Polls the status until `done` holds for it.
pub fn status_when(socket: &Path, done: impl Fn(&Status) -> bool) -> Status {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Some(s) = status(socket).filter(|s| done(s)) {
            return s;
        }
        assert!(Instant::now() < deadline, "status never got there");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A running daemon without `--duration`, driven through its socket.
pub struct Daemon {
    pub child: Child,
    pub socket: PathBuf,
}

impl Daemon {
    /// Starts `ehsd --config CONFIG` and waits for its socket.
    pub fn start(config_path: &Path, socket: PathBuf) -> Self {
        let child = ehsd(config_path, &[])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("ehsd starts");
        let deadline = Instant::now() + WAIT;
        while !socket.exists() {
            assert!(Instant::now() < deadline, "ehsd did not open its socket");
            std::thread::sleep(Duration::from_millis(20));
        }
        Self { child, socket }
    }

    /// One request, its response.
    pub fn request(&self, req: Request) -> Response {
        let mut client = Client::connect(&self.socket).expect("connects");
        client.request(&req).expect("answers").0
    }

    /// The status.
    pub fn status(&self) -> Status {
        match self.request(Request::Status) {
            Response::Status(s) => *s,
            other => panic!("not a status: {other:?}"),
        }
    }

    /// Waits for `state`.
    pub fn wait_state(&self, state: &str) -> Status {
        let deadline = Instant::now() + WAIT;
        loop {
            let s = self.status();
            if s.state == state {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "state {} instead of {state}",
                s.state
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// A request that must succeed.
    pub fn ok(&self, req: Request) {
        let r = self.request(req.clone());
        assert!(r.is_ok(), "{req:?}: {r:?}");
    }

    /// SIGTERM; waits for the exit.
    pub fn terminate(mut self) -> ExitStatus {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).expect("signal");
        let deadline = Instant::now() + WAIT;
        loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                return status;
            }
            assert!(Instant::now() < deadline, "ehsd did not stop on SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `config/sim.toml` as shipped, with its socket and black box in `dir`, the telemetry
/// CSV at `csv` and `extra` appended; written to `dir/ehsd.toml`.
pub fn shipped_sim(dir: &Path, csv: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(shipped("sim.toml")).expect("config/sim.toml");
    let text = text
        .replace(
            "black_box_dir = \"out/blackbox\"",
            &format!("black_box_dir = \"{}/blackbox\"", dir.display()),
        )
        .replace(
            "csv_path = \"out/ehsd-telemetry.csv\"",
            &format!("csv_path = \"{csv}\""),
        )
        .replace(
            "socket_path = \"out/ehsd.sock\"",
            &format!("socket_path = \"{}/ehsd.sock\"", dir.display()),
        );
    assert!(
        text.contains(&format!("csv_path = \"{csv}\"")),
        "config/sim.toml changed"
    );
    let path = dir.join("ehsd.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).expect("config");
    path
}

/// A `--duration` run of `config` to its end: the exit code, the summary, the log.
pub fn timed(config: &Path, seconds: f64) -> (Option<i32>, serde_json::Value, String) {
    let summary = config.with_file_name("summary.json");
    let out = ehsd(config, &["--duration", &seconds.to_string(), "--summary"])
        .arg(&summary)
        .output()
        .expect("ehsd runs");
    let log = String::from_utf8_lossy(&out.stderr).into_owned();
    let json = std::fs::read(&summary)
        .ok()
        .and_then(|s| serde_json::from_slice(&s).ok())
        .unwrap_or(serde_json::Value::Null);
    (out.status.code(), json, log)
}
