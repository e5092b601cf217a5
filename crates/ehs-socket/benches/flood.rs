//! `estop` and `status` under a flood of other clients, measured (never asserted):
//!
//! ```sh
//! cargo bench -p ehs-socket --bench flood [-- --socket PATH] [--trials N] [--same-uid] [--gap-ms MS]
//! ```
//!
//! The flood is the one of "Hardening, second pass": 60 clients sending `status` as
//! fast as they are answered and 60 silent connections, each connection opened again
//! as soon as the server closes it. Run as root, the flood runs as `nobody` (a member
//! of the socket's group who is not an operator) and the operator's requests as root;
//! otherwise, or with `--same-uid`, both share one uid. Each trial times, from
//! connect to answer: an `estop` on the e-stop socket (what `ehsctl estop` sends, with
//! the moment the handler had it), an `estop` line on the control socket sent
//! `--gap-ms` (default 0) after connecting, without resending (a connection closed
//! before its answer is counted as lost), `status`, and `reset`. A "busy" answer is
//! counted, not timed.
//!
//! Without `--socket`, the server runs here with a handler shaped like ehsd's (e-stop
//! flag set at once; everything else answered by a supervisor thread on a 10 ms
//! tick). With `--socket PATH` it measures a running ehsd (on the sim backend: it is
//! e-stopped and reset once per trial); its socket must let `nobody` connect.

use std::io::{Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use ehs_socket::{
    Client, ClientError, Handler, Request, Response, Server, TelemetryLine, send_estop,
};

/// Clients of the flood sending `status` as fast as they are answered.
const BUSY: usize = 60;
/// Silent connections of the flood.
const SILENT: usize = 60;

/// What a trial measured.
#[derive(Default)]
struct Samples {
    estop: Vec<Duration>,
    applied: Vec<Duration>,
    stream_estop: Vec<Duration>,
    stream_lost: usize,
    status: Vec<Duration>,
    reset: Vec<Duration>,
    busy: usize,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    if let Some(socket) = value("--flood") {
        let seconds: u64 = value("--seconds")
            .and_then(|s| s.parse().ok())
            .unwrap_or(60);
        flood(Path::new(&socket), Duration::from_secs(seconds));
        return;
    }
    let trials: usize = value("--trials")
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let gap = Duration::from_millis(value("--gap-ms").and_then(|s| s.parse().ok()).unwrap_or(0));
    let as_nobody = nix::unistd::geteuid().is_root() && !args.iter().any(|a| a == "--same-uid");
    match value("--socket") {
        Some(socket) => measure(Path::new(&socket), trials, gap, as_nobody, None),
        None => in_process(trials, gap, as_nobody),
    }
}

/// A handler shaped like ehsd's: e-stops at once, the rest by a supervisor tick.
struct Model {
    estop_at: Mutex<Option<Instant>>,
    supervisor: Mutex<Sender<Sender<Response>>>,
}

impl Handler for Model {
    fn handle(&self, req: Request) -> Response {
        if req == Request::Estop {
            self.estop_at
                .lock()
                .unwrap()
                .get_or_insert_with(Instant::now);
            return Response::message("e-stopped");
        }
        let (tx, rx) = channel();
        self.supervisor.lock().unwrap().send(tx).unwrap();
        rx.recv_timeout(Duration::from_secs(3))
            .unwrap_or_else(|_| Response::error("no answer"))
    }

    fn telemetry(&self, _: Option<&str>) -> Result<Option<TelemetryLine>, String> {
        Ok(None)
    }
}

fn in_process(trials: usize, gap: Duration, as_nobody: bool) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = dir.path().join("ehsd.sock");
    let server = Server::bind(&path, 0o666, None).unwrap();
    let (tx, rx) = channel::<Sender<Response>>();
    thread::spawn(move || {
        loop {
            thread::sleep(Duration::from_millis(10));
            while let Ok(reply) = rx.try_recv() {
                let _ = reply.send(Response::done());
            }
        }
    });
    let model = Arc::new(Model {
        estop_at: Mutex::new(None),
        supervisor: Mutex::new(tx),
    });
    let shutdown = Arc::new(AtomicBool::new(false));
    let serving = {
        let (model, shutdown) = (model.clone(), shutdown.clone());
        thread::spawn(move || server.serve(&*model, &shutdown))
    };
    measure(&path, trials, gap, as_nobody, Some(&model));
    shutdown.store(true, Ordering::Release);
    serving.join().unwrap().unwrap();
}

/// Floods `socket` from a child process (as `nobody` if `as_nobody`), then measures.
fn measure(socket: &Path, trials: usize, gap: Duration, as_nobody: bool, model: Option<&Model>) {
    let mut child = spawn_flood(socket, trials, as_nobody);
    thread::sleep(Duration::from_secs(3)); // the flood connected and running
    let mut s = Samples::default();
    for _ in 0..trials {
        let take_applied =
            |model: Option<&Model>| model.and_then(|m| m.estop_at.lock().unwrap().take());
        let start = Instant::now();
        let (answer, _) = send_estop(socket).expect("the e-stop socket answers");
        s.estop.push(start.elapsed());
        assert!(answer.is_ok(), "estop: {answer:?}");
        if let Some(at) = take_applied(model) {
            s.applied.push(at - start);
        }
        let start = Instant::now();
        match stream_estop(socket, gap) {
            Ok(Response::Error(e)) if e.starts_with("ehsd is busy") => s.busy += 1,
            Ok(answer) if answer.is_ok() => s.stream_estop.push(start.elapsed()),
            Ok(answer) => panic!("estop: {answer:?}"),
            Err(_) => s.stream_lost += 1,
        }
        let _ = take_applied(model);
        for (request, samples) in [
            (Request::Status, &mut s.status),
            (Request::Reset, &mut s.reset),
        ] {
            let start = Instant::now();
            match ask(socket, &request) {
                Response::Error(e) if e.starts_with("ehsd is busy") => s.busy += 1,
                Response::Error(e) => panic!("{}: {e}", request.cmd()),
                _ => samples.push(start.elapsed()),
            }
        }
        thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    let flooder = if as_nobody { "nobody" } else { "the same uid" };
    println!(
        "flood: {BUSY} clients sending status as fast as answered + {SILENT} silent connections as {flooder}; {trials} trials"
    );
    report("estop (e-stop socket)", &mut s.estop);
    report("  in the handler", &mut s.applied);
    report(&format!("estop line, {gap:?} gap"), &mut s.stream_estop);
    println!("  lost (closed unanswered) {} of {trials}", s.stream_lost);
    report("status answered", &mut s.status);
    report("reset answered", &mut s.reset);
    println!("refused busy            {}", s.busy);
}

/// An `estop` line on the control socket, `gap` after connecting; no resend.
fn stream_estop(socket: &Path, gap: Duration) -> Result<Response, ClientError> {
    let mut client = Client::connect(socket)?;
    thread::sleep(gap);
    client.request(&Request::Estop).map(|(r, _)| r)
}

fn spawn_flood(socket: &Path, trials: usize, as_nobody: bool) -> Child {
    let seconds = 10 + trials / 5;
    let mut command = Command::new(std::env::current_exe().unwrap());
    command
        .arg("--flood")
        .arg(socket)
        .args(["--seconds", &seconds.to_string()]);
    if as_nobody {
        command.uid(65534).gid(65534);
    }
    command.spawn().expect("the flood starts")
}

fn ask(socket: &Path, request: &Request) -> Response {
    let mut client = Client::connect(socket).expect("connects");
    client.request(request).expect("answers").0
}

fn report(what: &str, samples: &mut [Duration]) {
    if samples.is_empty() {
        println!("{what:<24} none");
        return;
    }
    samples.sort();
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "{what:<24} p50 {:7.3} ms  p90 {:7.3} ms  p99 {:7.3} ms  max {:7.3} ms  ({} samples)",
        ms(at(0.5)),
        ms(at(0.9)),
        ms(at(0.99)),
        ms(at(1.0)),
        samples.len()
    );
}

/// The flood itself, for `seconds`: each thread keeps one connection going.
fn flood(socket: &Path, seconds: Duration) {
    let end = Instant::now() + seconds;
    let socket: PathBuf = socket.to_path_buf();
    let threads: Vec<_> = (0..BUSY + SILENT)
        .map(|i| {
            let socket = socket.clone();
            thread::spawn(move || {
                while Instant::now() < end {
                    match UnixStream::connect(&socket) {
                        Ok(stream) => hold(stream, i < BUSY, end),
                        Err(_) => thread::sleep(Duration::from_millis(1)),
                    }
                }
            })
        })
        .collect();
    for t in threads {
        let _ = t.join();
    }
}

/// One flood connection until the server closes it: `busy` sends `status` again as
/// soon as an answer has come; otherwise it sends nothing.
fn hold(mut stream: UnixStream, busy: bool, end: Instant) {
    stream
        .set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let mut buf = [0u8; 16 << 10];
    while Instant::now() < end {
        if busy && stream.write_all(b"{\"cmd\":\"status\"}\n").is_err() {
            return;
        }
        // Until a newline (an answer) or the server closes the connection.
        loop {
            match stream.read(&mut buf) {
                Ok(0) => return,
                Ok(n) if buf[..n].contains(&b'\n') => break,
                Ok(_) => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if Instant::now() >= end {
                        return;
                    }
                }
                Err(_) => return,
            }
        }
    }
}
