//! A real server on a temporary socket with a fake daemon behind it.

#![allow(dead_code)] // each test binary uses a different subset

pub mod other_uid;

use std::io::{self, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ehs_socket::{
    Clock, FaultInfo, Handler, Percentiles, Request, Response, Server, SocketLimits, Status,
    TelemetryLine,
};

pub const ARM_REFUSAL: &str =
    "Arm refused while faulted: arm needs the disabled state (reset a latched fault first)";

/// Answers like a daemon whose joint is running, and records every request. While its
/// gate is closed, `start` waits in the handler.
#[derive(Default)]
pub struct Fake {
    requests: Mutex<Vec<Request>>,
    recorded: Condvar,
    ticks: AtomicU64,
    pub gate: Gate,
}

/// How long a test waits for something the server must do before it calls it hung.
const HANG_GUARD: Duration = Duration::from_secs(20);

/// Holds `start` requests in the handler until opened.
#[derive(Default)]
pub struct Gate {
    closed: Mutex<bool>,
    changed: Condvar,
    waiting: AtomicU64,
}

impl Gate {
    pub fn close(&self) {
        *self.closed.lock().unwrap() = true;
    }

    pub fn open(&self) {
        *self.closed.lock().unwrap() = false;
        self.changed.notify_all();
    }

    /// Requests held right now.
    pub fn waiting(&self) -> u64 {
        self.waiting.load(Ordering::Acquire)
    }

    /// Blocks until `n` requests are held (a guard panics after 20 s).
    pub fn await_waiting(&self, n: u64) {
        let closed = self.closed.lock().unwrap();
        let (_closed, timeout) = self
            .changed
            .wait_timeout_while(closed, HANG_GUARD, |_| self.waiting() < n)
            .unwrap();
        assert!(
            !timeout.timed_out(),
            "{} of {n} requests held",
            self.waiting()
        );
    }

    fn pass(&self) {
        let mut closed = self.closed.lock().unwrap();
        self.waiting.fetch_add(1, Ordering::AcqRel);
        self.changed.notify_all();
        while *closed {
            closed = self.changed.wait(closed).unwrap();
        }
        self.waiting.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A clock that moves only when told (it starts an hour after its origin).
pub struct ManualClock {
    now: Mutex<Duration>,
}

impl ManualClock {
    pub fn new() -> Arc<Self> {
        Arc::new(Self {
            now: Mutex::new(Duration::from_secs(3600)),
        })
    }

    pub fn advance(&self, by: Duration) {
        *self.now.lock().unwrap() += by;
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> Result<u64, nix::errno::Errno> {
        Ok(u64::try_from(self.now.lock().unwrap().as_nanos()).unwrap())
    }

    /// The server never sleeps on its clock; a sleep here would wait for `advance`.
    fn sleep_until_ns(&self, _deadline_ns: u64) -> Result<u32, nix::errno::Errno> {
        Ok(0)
    }
}

pub fn status() -> Status {
    Status {
        state: ehs_telemetry::StateCode::Running,
        fault: None,
        degraded: false,
        uptime_s: 42.0,
        cycles: 42_000,
        overruns: 1,
        trajectory: "sine".into(),
        config_path: "/etc/ehsd/ehsd.toml".into(),
        last_reload: None,
        wakeup_latency_us: Percentiles {
            p50: 5.0,
            p99: 12.0,
            p999: 20.0,
            max: 31.0,
        },
        exec_time_us: Percentiles {
            p50: 40.0,
            p99: 55.0,
            p999: 61.0,
            max: 70.0,
        },
        theta_deg: 10.5,
        ref_deg: 10.75,
        current_ma: 3.25,
        divergence_deg: 0.01,
        estimates: ehs_telemetry::Estimates {
            dead_time_s: 0.1,
            dead_time_at_limit: false,
            flow_gain_ratio: 1.0,
            supply_pa: 10.0e6,
            inertia_kg_m2: 1.0,
            damping_nm_s_rad: 5.0,
            gravity_torque_nm: 23.5,
            external_torque_nm: 0.0,
            implausible: None,
        },
        warnings: Vec::new(),
        limits: None,
        config_sha256: String::new(),
        joints: Vec::new(),
        buses: Vec::new(),
    }
}

pub fn velocity_fault() -> FaultInfo {
    FaultInfo {
        joint: "hip".into(),
        code: 302,
        kind: "VelocityLimit".into(),
        category: 1,
        reason: "joint speed beyond its limit".into(),
        value: Some(4.5),
    }
}

impl Fake {
    /// Blocks until the handler has had `n` requests (a guard panics after 20 s).
    pub fn await_requests(&self, n: usize) {
        let requests = self.requests.lock().unwrap();
        let (requests, timeout) = self
            .recorded
            .wait_timeout_while(requests, HANG_GUARD, |r| r.len() < n)
            .unwrap();
        assert!(
            !timeout.timed_out(),
            "{} of {n} requests: {requests:?}",
            requests.len()
        );
    }
}

impl Handler for Fake {
    fn handle(&self, req: Request) -> Response {
        self.requests.lock().unwrap().push(req.clone());
        self.recorded.notify_all();
        match req {
            Request::Status => Response::status(status()),
            Request::Arm => Response::error(ARM_REFUSAL),
            Request::Estop => Response::message("e-stopped"),
            Request::Reload => panic!("simulated handler bug"),
            Request::Trajectory { name, .. } => Response::message(format!("trajectory {name}")),
            Request::UploadTrajectory { name, csv, .. } => {
                Response::message(format!("uploaded {name}: {} bytes", csv.len()))
            }
            Request::Telemetry { .. } => panic!("telemetry must not reach the handler"),
            Request::Start { .. } => {
                self.gate.pass();
                Response::done()
            }
            Request::Stop | Request::Reset => Response::done(),
        }
    }

    fn telemetry(&self, joint: Option<&str>) -> Result<Option<TelemetryLine>, String> {
        if let Some(name) = joint.filter(|name| *name != "hip") {
            return Err(format!("no joint '{name}' (joints: hip)"));
        }
        let n = self.ticks.fetch_add(1, Ordering::Relaxed);
        // Every third tick has no fresh sample.
        Ok((n % 3 != 2).then_some(TelemetryLine {
            t_s: n as f64 * 0.001,
            state: ehs_telemetry::StateCode::Running,
            theta_deg: 10.0,
            ref_deg: 10.5,
            current_ma: 3.0,
            pl_mpa: 2.0,
            latency_us: 6.0,
            exec_us: 41.0,
            divergence_deg: 0.01,
            dead_time_est_s: 0.1,
        }))
    }
}

/// A server thread; stopped and joined on drop.
pub struct TestServer {
    pub dir: tempfile::TempDir,
    pub path: PathBuf,
    pub fake: Arc<Fake>,
    shutdown: Arc<AtomicBool>,
    thread: Option<JoinHandle<io::Result<()>>>,
}

impl TestServer {
    pub fn start() -> Self {
        Self::start_with(|server| server)
    }

    /// A server set up by `setup` (limits, access, clock).
    pub fn start_with(setup: impl FnOnce(Server) -> Server) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ehsd.sock");
        let server = setup(Server::bind(&path, 0o660, None).unwrap());
        let fake = Arc::new(Fake::default());
        let shutdown = Arc::new(AtomicBool::new(false));
        let thread = {
            let (fake, shutdown) = (fake.clone(), shutdown.clone());
            std::thread::spawn(move || server.serve(&*fake, &shutdown))
        };
        Self {
            dir,
            path,
            fake,
            shutdown,
            thread: Some(thread),
        }
    }

    pub fn requests(&self) -> Vec<Request> {
        self.fake.requests.lock().unwrap().clone()
    }

    /// Raises the shutdown flag and waits for `serve` to return; how long it took.
    pub fn stop(&mut self) -> Duration {
        let start = Instant::now();
        self.shutdown.store(true, Ordering::Release);
        if let Some(thread) = self.thread.take() {
            thread.join().unwrap().unwrap();
        }
        start.elapsed()
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        // A test that failed with a request held must not hang the others.
        self.fake.gate.open();
        self.shutdown.store(true, Ordering::Release);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// A raw connection. Its reads give up after 20 s: a guard against a hung test, never
/// what a test asserts.
pub fn connect(server: &TestServer) -> UnixStream {
    let stream = UnixStream::connect(&server.path).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    stream
}

/// True while the server has neither answered nor closed `stream` (nothing to read).
pub fn is_quiet(stream: &UnixStream) -> bool {
    stream.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 1];
    let quiet = matches!(
        (&mut &*stream).read(&mut buf),
        Err(e) if e.kind() == io::ErrorKind::WouldBlock
    );
    stream.set_nonblocking(false).unwrap();
    quiet
}

/// Reads one line (without the newline) byte by byte, so nothing after it is consumed.
pub fn read_line(stream: &mut UnixStream) -> String {
    let mut line = Vec::new();
    let mut byte = [0u8; 1];
    loop {
        match stream.read(&mut byte) {
            Ok(0) => break,
            Ok(_) if byte[0] == b'\n' => break,
            Ok(_) => line.push(byte[0]),
            Err(e) => panic!("reading a line: {e}"),
        }
    }
    String::from_utf8(line).unwrap()
}

/// True once the server has closed `stream` (end of file or reset).
pub fn is_closed(stream: &mut UnixStream) -> bool {
    let mut buf = [0u8; 64];
    match stream.read(&mut buf) {
        Ok(0) => true,
        Ok(_) => false,
        Err(e) => e.kind() == io::ErrorKind::ConnectionReset,
    }
}

/// Sends `bytes` on a new connection and returns the first line of the answer.
pub fn exchange(server: &TestServer, bytes: &[u8]) -> (String, UnixStream) {
    let mut stream = connect(server);
    stream.write_all(bytes).unwrap();
    let line = read_line(&mut stream);
    (line, stream)
}

/// A status request on a new connection succeeds.
pub fn status_works(server: &TestServer) -> bool {
    let (line, _) = exchange(server, b"{\"cmd\":\"status\"}\n");
    matches!(serde_json::from_str(&line), Ok(Response::Status(_)))
}

/// A server on a manual clock with the idle timeout `timeout` and `per_uid` turns.
pub fn on_manual_clock(timeout: Duration, per_uid: usize) -> (TestServer, Arc<ManualClock>) {
    let clock = ManualClock::new();
    let server_clock = clock.clone();
    let server = TestServer::start_with(move |server| {
        server.with_clock(server_clock).with_limits(SocketLimits {
            connections_per_uid: per_uid,
            idle_timeout: timeout,
        })
    });
    (server, clock)
}

/// A response line, parsed.
pub fn response(line: &str) -> Response {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("bad response {line:?}: {e}"))
}

/// The error of an error response line.
pub fn error_of(line: &str) -> String {
    match response(line) {
        Response::Error(e) => e,
        other => panic!("expected an error, got {other:?}"),
    }
}
