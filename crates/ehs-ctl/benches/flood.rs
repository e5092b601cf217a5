//! `estop` and `status` under a flood of other clients, measured (never asserted):
//!
//! ```sh
//! cargo bench -p ehs-ctl --bench flood [-- --socket PATH] [--trials N] [--same-uid]
//! ```
//!
//! The flood is issue 10's: 8 clients that keep their connection and send `status`
//! every 1.5 s, and 60 silent connections, each opened again as soon as the server
//! closes it. Run as root, the flood runs as `nobody` (a member of the socket's group
//! who is not an operator, as in the issue) and the operator's requests as root;
//! otherwise, or with `--same-uid`, both share one uid and its connection limit (the
//! operator's `estop` then goes through the grace given to a connection over it, and
//! `status` may be refused: counted, not timed). Each trial opens a
//! connection and times `estop` (with the moment the handler had it), then `reset`
//! and `status`, from connect to answer.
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

use ehs_ctl::{Client, Handler, Request, Response, Server, TelemetryLine};

/// Clients of the flood that send `status` every [`STATUS_EVERY`].
const STATUS_CLIENTS: usize = 8;
const STATUS_EVERY: Duration = Duration::from_millis(1500);
/// Silent connections of the flood.
const SILENT: usize = 60;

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
    let as_nobody = nix::unistd::geteuid().is_root() && !args.iter().any(|a| a == "--same-uid");
    match value("--socket") {
        Some(socket) => measure(Path::new(&socket), trials, as_nobody, None),
        None => in_process(trials, as_nobody),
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
            *self.estop_at.lock().unwrap() = Some(Instant::now());
            return Response::message("e-stopped");
        }
        let (tx, rx) = channel();
        self.supervisor.lock().unwrap().send(tx).unwrap();
        rx.recv_timeout(Duration::from_secs(3))
            .unwrap_or_else(|_| Response::error("no answer"))
    }

    fn telemetry(&self) -> Option<TelemetryLine> {
        None
    }
}

fn in_process(trials: usize, as_nobody: bool) {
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
    measure(&path, trials, as_nobody, Some(&model));
    shutdown.store(true, Ordering::Release);
    serving.join().unwrap().unwrap();
}

/// Floods `socket` from a child process (as `nobody` if `as_nobody`), then measures.
fn measure(socket: &Path, trials: usize, as_nobody: bool, model: Option<&Model>) {
    let mut child = spawn_flood(socket, trials, as_nobody);
    thread::sleep(Duration::from_secs(3)); // the flood connected and running
    let (mut estop, mut applied, mut status) = (Vec::new(), Vec::new(), Vec::new());
    let mut busy = 0;
    for _ in 0..trials {
        let start = Instant::now();
        let answer = ask(socket, &Request::Estop);
        estop.push(start.elapsed());
        assert!(answer.is_ok(), "estop: {answer:?}");
        if let Some(at) = model.and_then(|m| m.estop_at.lock().unwrap().take()) {
            applied.push(at - start);
        }
        let start = Instant::now();
        match ask(socket, &Request::Status) {
            Response::Error(e) if e.starts_with("ehsd is busy") => busy += 1,
            Response::Error(e) => panic!("status: {e}"),
            _ => status.push(start.elapsed()),
        }
        while let Response::Error(e) = ask(socket, &Request::Reset) {
            assert!(e.starts_with("ehsd is busy"), "reset: {e}");
            thread::sleep(Duration::from_millis(5));
        }
        thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    let flooder = if as_nobody { "nobody" } else { "the same uid" };
    println!(
        "flood: {STATUS_CLIENTS} status clients every {STATUS_EVERY:?} + {SILENT} silent connections as {flooder}; {trials} trials"
    );
    report("estop answered", &mut estop);
    if !applied.is_empty() {
        report("estop in the handler", &mut applied);
    }
    report("status answered", &mut status);
    println!("status refused busy     {busy} of {trials}");
}

fn spawn_flood(socket: &Path, trials: usize, as_nobody: bool) -> Child {
    let seconds = 10 + trials / 10;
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
        println!("{what:<22} none");
        return;
    }
    samples.sort();
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "{what:<22} p50 {:7.3} ms  p99 {:7.3} ms  max {:7.3} ms",
        ms(at(0.5)),
        ms(at(0.99)),
        ms(at(1.0))
    );
}

/// The flood itself, for `seconds`.
fn flood(socket: &Path, seconds: Duration) {
    let end = Instant::now() + seconds;
    let socket: PathBuf = socket.to_path_buf();
    let mut threads = Vec::new();
    for _ in 0..STATUS_CLIENTS {
        let socket = socket.clone();
        threads.push(thread::spawn(move || {
            while Instant::now() < end {
                let Ok(mut stream) = UnixStream::connect(&socket) else {
                    thread::sleep(Duration::from_millis(10));
                    continue;
                };
                stream
                    .set_read_timeout(Some(Duration::from_secs(5)))
                    .unwrap();
                let mut buf = [0u8; 8192];
                while Instant::now() < end
                    && stream.write_all(b"{\"cmd\":\"status\"}\n").is_ok()
                    && stream.read(&mut buf).is_ok_and(|n| n > 0)
                {
                    thread::sleep(STATUS_EVERY);
                }
            }
        }));
    }
    for _ in 0..SILENT {
        let socket = socket.clone();
        threads.push(thread::spawn(move || {
            while Instant::now() < end {
                match UnixStream::connect(&socket) {
                    Ok(mut stream) => {
                        stream
                            .set_read_timeout(Some(Duration::from_secs(1)))
                            .unwrap();
                        let mut buf = [0u8; 512];
                        // Held, sending nothing, until the server closes it.
                        while Instant::now() < end {
                            match stream.read(&mut buf) {
                                Ok(0) => break,
                                Ok(_) => {}
                                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                                Err(_) => break,
                            }
                        }
                    }
                    Err(_) => thread::sleep(Duration::from_millis(10)),
                }
            }
        }));
    }
    for t in threads {
        let _ = t.join();
    }
}
