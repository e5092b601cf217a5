//! The server on a real socket: every command, bad input of every kind, stuck and
//! vanishing clients, connection caps, shutdown, and binding rules. Timeouts run on an
//! injected clock; that a connection is served without waiting for another is shown
//! by the order of events, never by how long something took.

mod common;

use std::fs;
use std::io::Write;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::thread;
use std::time::{Duration, Instant};

use common::{
    ARM_REFUSAL, ManualClock, TestServer, connect, exchange, is_closed, is_quiet, read_line,
    status_works,
};
use ehs_ctl::{
    BindError, ESTOP_GRACE, Limits, MAX_TELEMETRY_STREAMS_PER_UID, Request, Response, Server,
    TelemetryLine,
};

fn response(line: &str) -> Response {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("bad response {line:?}: {e}"))
}

fn error_of(line: &str) -> String {
    match response(line) {
        Response::Error(e) => e,
        other => panic!("expected an error, got {other:?}"),
    }
}

/// Retries `f` for up to 3 s (for effects the server applies asynchronously).
fn eventually(mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn every_command_is_answered_in_order_on_one_connection() {
    let server = TestServer::start();
    let requests = [
        Request::Status,
        Request::Arm,
        Request::Start {
            trajectory: Some("gait".into()),
        },
        Request::Stop,
        Request::Estop,
        Request::Reset,
        Request::Trajectory {
            name: "excitation".into(),
        },
        Request::UploadTrajectory {
            name: "/data/walk.csv".into(),
            csv: "time_s,angle_rad\n0,0\n1,0.1\n".into(),
        },
    ];
    let mut stream = connect(&server);
    let mut batch = String::new();
    for request in &requests {
        batch += &serde_json::to_string(request).unwrap();
        batch.push('\n');
    }
    stream.write_all(batch.as_bytes()).unwrap();
    let answers: Vec<Response> = requests
        .iter()
        .map(|_| response(&read_line(&mut stream)))
        .collect();
    assert_eq!(answers[0], Response::status(common::status()));
    assert_eq!(answers[1], Response::error(ARM_REFUSAL));
    assert_eq!(answers[2], Response::done());
    assert_eq!(answers[3], Response::done());
    assert_eq!(answers[4], Response::message("e-stopped"));
    assert_eq!(answers[5], Response::done());
    assert_eq!(answers[6], Response::message("trajectory excitation"));
    assert_eq!(
        answers[7],
        Response::message("uploaded /data/walk.csv: 27 bytes")
    );
    // The e-stop reached the handler as soon as it was read, ahead of those queued
    // behind the first (which its worker may have taken already).
    let mut handled = server.requests();
    let at = handled.iter().position(|r| *r == Request::Estop).unwrap();
    assert!(at <= 1, "e-stop handled at {at}: {handled:?}");
    handled.remove(at);
    let rest: Vec<Request> = requests
        .into_iter()
        .filter(|r| *r != Request::Estop)
        .collect();
    assert_eq!(handled, rest);
}

#[test]
fn bad_requests_get_an_error_close_the_connection_and_disturb_nothing() {
    let server = TestServer::start();
    let mut oversized = br#"{"cmd":"trajectory","name":"/"#.to_vec();
    oversized.resize(5000, b'a');
    oversized.extend_from_slice(b".csv\"}\n");
    let cases: [(&[u8], &str); 7] = [
        (
            b"{\"cmd\": \"status\"\n",
            "invalid request: EOF while parsing",
        ),
        (b"{\"cmd\":\"launch\"}\n", "unknown variant `launch`"),
        (
            b"{\"cmd\":\"stop\",\"force\":true}\n",
            "unknown field `force`",
        ),
        (&oversized, "request longer than 4096 bytes"),
        (
            b"\x00\xff\xfe\x12garbage\x80\n",
            "request is not valid UTF-8",
        ),
        (b"\x01\x02binary\n", "invalid request: expected value"),
        (b"\n", "empty request"),
    ];
    for (bytes, expected) in cases {
        let (line, mut stream) = exchange(&server, bytes);
        let error = error_of(&line);
        assert!(error.contains(expected), "{error:?} lacks {expected:?}");
        assert!(
            is_closed(&mut stream),
            "connection left open after {error:?}"
        );
        assert!(status_works(&server));
    }
    assert_eq!(server.requests().len(), cases.len());
    assert!(server.requests().iter().all(|r| *r == Request::Status));
}

/// A server on a manual clock with the idle timeout `timeout`.
fn on_manual_clock(timeout: Duration, per_uid: usize) -> (TestServer, Arc<ManualClock>) {
    let clock = ManualClock::new();
    let server_clock = clock.clone();
    let server = TestServer::start_with(move |server| {
        server.with_clock(server_clock).with_limits(Limits {
            connections_per_uid: per_uid,
            idle_timeout: timeout,
        })
    });
    (server, clock)
}

#[test]
fn a_silent_client_is_closed_at_the_idle_timeout_and_blocks_nobody() {
    let timeout = Duration::from_millis(800);
    let (server, clock) = on_manual_clock(timeout, 8);
    let mut silent = connect(&server);
    assert!(status_works(&server));
    assert!(status_works(&server));
    clock.advance(timeout - Duration::from_millis(1));
    assert!(
        status_works(&server),
        "a turn of the loop after the clock moved"
    );
    assert!(is_quiet(&silent), "closed before its timeout");
    clock.advance(Duration::from_millis(1));
    let line = read_line(&mut silent);
    assert_eq!(error_of(&line), "no complete request within 0.8 s; closing");
    assert!(is_closed(&mut silent));
}

#[test]
fn a_request_trickled_past_the_timeout_is_cut_off() {
    let (server, clock) = on_manual_clock(Duration::from_millis(400), 8);
    let mut stream = connect(&server);
    stream.write_all(b"{\"cmd\":").unwrap();
    // Accepted (connections are accepted in order) before the clock moves.
    assert!(status_works(&server));
    clock.advance(Duration::from_millis(300));
    stream.write_all(b"\"sta").unwrap();
    assert!(status_works(&server));
    assert!(is_quiet(&stream));
    clock.advance(Duration::from_millis(100));
    assert!(error_of(&read_line(&mut stream)).starts_with("no complete request"));
    assert_eq!(server.requests(), [Request::Status, Request::Status]);
}

#[test]
fn no_request_waits_behind_another_connections_request() {
    let server = TestServer::start();
    server.fake.gate.close();
    let (_, mut held) = exchange_later(&server, b"{\"cmd\":\"start\"}\n");
    assert!(eventually(|| server.fake.gate.waiting() == 1));
    // The handler is busy with `held`: others are answered all the same.
    assert!(status_works(&server));
    let (estop, _) = exchange(&server, b"{\"cmd\":\"estop\"}\n");
    assert_eq!(response(&estop), Response::message("e-stopped"));
    let (stop, _) = exchange(&server, b"{\"cmd\":\"stop\"}\n");
    assert_eq!(response(&stop), Response::done());
    assert!(is_quiet(&held), "answered before its handler returned");
    server.fake.gate.open();
    assert_eq!(response(&read_line(&mut held)), Response::done());
}

#[test]
fn an_estop_behind_a_held_request_runs_at_once_and_is_answered_in_order() {
    let server = TestServer::start();
    server.fake.gate.close();
    let (_, mut stream) = exchange_later(&server, b"{\"cmd\":\"start\"}\n{\"cmd\":\"estop\"}\n");
    // The e-stop runs while `start` is held in the handler (or not yet in it).
    assert!(eventually(|| server.requests().contains(&Request::Estop)));
    assert!(eventually(|| server.fake.gate.waiting() == 1));
    assert!(
        is_quiet(&stream),
        "the e-stop's answer must wait for start's"
    );
    server.fake.gate.open();
    assert_eq!(response(&read_line(&mut stream)), Response::done());
    assert_eq!(
        response(&read_line(&mut stream)),
        Response::message("e-stopped")
    );
    assert_eq!(server.requests().len(), 2);
}

/// Sends `bytes` on a new connection without waiting for an answer.
fn exchange_later(server: &TestServer, bytes: &[u8]) -> ((), UnixStream) {
    let mut stream = connect(server);
    stream.write_all(bytes).unwrap();
    ((), stream)
}

fn open_telemetry(server: &TestServer, rate_hz: u32) -> (Response, UnixStream) {
    let request = format!("{{\"cmd\":\"telemetry\",\"rate_hz\":{rate_hz}}}\n");
    let (line, stream) = exchange(server, request.as_bytes());
    (response(&line), stream)
}

#[test]
fn telemetry_streams_samples_and_survives_a_client_vanishing() {
    let server = TestServer::start();
    let (ack, mut stream) = open_telemetry(&server, 200);
    assert_eq!(ack, Response::Telemetry { rate_hz: 200 });
    let start = Instant::now();
    let samples: Vec<TelemetryLine> = (0..10)
        .map(|_| serde_json::from_str(&read_line(&mut stream)).unwrap())
        .collect();
    // 10 samples need 15 ticks (every third tick has none): at least 70 ms at 200 Hz.
    assert!(
        start.elapsed() >= Duration::from_millis(60),
        "{:?}",
        start.elapsed()
    );
    assert!(samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
    assert_eq!(samples[0].state, "running");
    drop(stream);
    assert!(status_works(&server));
    assert_eq!(server.requests(), [Request::Status]);

    let (ack, _) = open_telemetry(&server, 5000);
    assert_eq!(
        ack,
        Response::error("invalid request: rate_hz must be 1 to 1000, got 5000")
    );
    let (line, mut stream) = exchange(&server, b"{\"cmd\":\"telemetry\"}\n");
    assert_eq!(response(&line), Response::Telemetry { rate_hz: 50 });
    serde_json::from_str::<TelemetryLine>(&read_line(&mut stream)).unwrap();
}

#[test]
fn telemetry_continues_after_the_client_half_closes() {
    let server = TestServer::start();
    let mut stream = connect(&server);
    stream
        .write_all(b"{\"cmd\":\"telemetry\",\"rate_hz\":100}\n")
        .unwrap();
    stream.shutdown(std::net::Shutdown::Write).unwrap();
    assert_eq!(
        response(&read_line(&mut stream)),
        Response::Telemetry { rate_hz: 100 }
    );
    for _ in 0..5 {
        serde_json::from_str::<TelemetryLine>(&read_line(&mut stream)).unwrap();
    }
}

#[test]
fn telemetry_streams_are_capped_and_their_slots_come_back() {
    let server = TestServer::start();
    let streams: Vec<_> = (0..MAX_TELEMETRY_STREAMS_PER_UID)
        .map(|_| {
            let (ack, stream) = open_telemetry(&server, 10);
            assert_eq!(ack, Response::Telemetry { rate_hz: 10 });
            stream
        })
        .collect();
    let (refused, _) = open_telemetry(&server, 10);
    let uid = nix::unistd::geteuid();
    assert_eq!(
        refused,
        Response::error(format!(
            "too many telemetry streams (uid {uid} has 4 open); try again later"
        ))
    );
    assert!(status_works(&server), "commands must still get through");
    drop(streams);
    assert!(eventually(|| open_telemetry(&server, 10).0.is_ok()));
}

#[test]
fn a_uid_at_its_limit_makes_room_by_closing_its_own_oldest_idle_connection() {
    let (server, _clock) = on_manual_clock(Duration::from_secs(10), 3);
    let uid = nix::unistd::geteuid();
    let mut idle: Vec<_> = (0..3).map(|_| connect(&server)).collect();
    let (status, _) = exchange(&server, b"{\"cmd\":\"status\"}\n");
    assert!(matches!(response(&status), Response::Status(_)), "{status}");
    assert_eq!(
        error_of(&read_line(&mut idle[0])),
        format!("closed: uid {uid} opened a newer control connection over its limit of 3")
    );
    assert!(is_closed(&mut idle[0]));
    assert!(is_quiet(&idle[1]), "only the oldest made room");
}

#[test]
fn a_uid_whose_connections_are_all_streaming_still_gets_estop_through_and_nothing_else() {
    let (server, _clock) = on_manual_clock(Duration::from_secs(10), 2);
    let uid = nix::unistd::geteuid();
    let streams: Vec<_> = (0..2).map(|_| open_telemetry(&server, 10)).collect();
    // Nothing idle to close: over its limit, a connection may only e-stop.
    let (busy, mut stream) = exchange(&server, b"{\"cmd\":\"status\"}\n");
    assert_eq!(
        error_of(&busy),
        format!(
            "ehsd is busy: uid {uid} has 2 control connections open, its limit; close some and try again"
        )
    );
    assert!(is_closed(&mut stream));
    let (estop, _) = exchange(&server, b"{\"cmd\":\"estop\"}\n");
    assert_eq!(response(&estop), Response::message("e-stopped"));
    assert!(server.requests().contains(&Request::Estop));

    drop(streams);
    assert!(eventually(|| status_works(&server)));
}

#[test]
fn a_refused_connection_that_sends_nothing_is_closed_when_its_estop_grace_runs_out() {
    let (server, clock) = on_manual_clock(Duration::from_secs(10), 2);
    let uid = nix::unistd::geteuid();
    let _streams: Vec<_> = (0..2).map(|_| open_telemetry(&server, 10)).collect();
    let busy = format!(
        "ehsd is busy: uid {uid} has 2 control connections open, its limit; close some and try again"
    );
    let mut silent = connect(&server);
    // A later connection's refusal is answered at once; the server accepts in
    // order, so the silent one was accepted (its grace started) before it.
    let turn = || {
        let (line, _) = exchange(&server, b"{\"cmd\":\"status\"}\n");
        assert_eq!(error_of(&line), busy);
    };
    turn();
    clock.advance(ESTOP_GRACE - Duration::from_millis(1));
    turn();
    assert!(is_quiet(&silent), "refused before its grace ran out");
    clock.advance(Duration::from_millis(1));
    assert_eq!(error_of(&read_line(&mut silent)), busy);
    assert!(is_closed(&mut silent));
}

#[test]
fn a_flood_of_one_uid_cannot_crowd_out_its_estop() {
    let (server, _clock) = on_manual_clock(Duration::from_secs(10), 1);
    let uid = nix::unistd::geteuid();
    let _held = connect(&server);
    // Silent connections at the limit: each closes the one before it (the clock
    // stands still, so no idle timeout has run out); the e-stop's closes the last.
    let mut flood: Vec<_> = (0..40).map(|_| connect(&server)).collect();
    let (estop, _) = exchange(&server, b"{\"cmd\":\"estop\"}\n");
    assert_eq!(response(&estop), Response::message("e-stopped"));
    for i in [0, 39] {
        let stream = &mut flood[i];
        assert!(error_of(&read_line(stream)).starts_with(&format!("closed: uid {uid}")));
        assert!(is_closed(stream));
    }
}

#[test]
fn a_non_operator_may_watch_and_estop_but_not_command() {
    let uid = nix::unistd::geteuid();
    let server = TestServer::start_with(|s| s.with_access(ehs_ctl::Access::new(vec![], None)));
    let mut stream = connect(&server);
    stream
        .write_all(b"{\"cmd\":\"arm\"}\n{\"cmd\":\"trajectory\",\"name\":\"gait\"}\n{\"cmd\":\"status\"}\n{\"cmd\":\"estop\"}\n")
        .unwrap();
    for cmd in ["arm", "trajectory"] {
        assert_eq!(
            error_of(&read_line(&mut stream)),
            format!("{cmd} is for operators (nobody); uid {uid} is not one")
        );
    }
    assert!(matches!(
        response(&read_line(&mut stream)),
        Response::Status(_)
    ));
    assert_eq!(
        response(&read_line(&mut stream)),
        Response::message("e-stopped")
    );
    let mut seen = server.requests();
    seen.sort_by_key(Request::cmd);
    assert_eq!(
        seen,
        [Request::Estop, Request::Status],
        "arm and trajectory held back"
    );

    let operators =
        TestServer::start_with(|s| s.with_access(ehs_ctl::Access::new(vec![uid.as_raw()], None)));
    let (arm, _) = exchange(&operators, b"{\"cmd\":\"arm\"}\n");
    assert_eq!(error_of(&arm), ARM_REFUSAL, "reached the handler");
}

#[test]
fn only_an_operator_may_send_a_long_upload() {
    let csv = format!("time_s,angle_rad\n{}", "0.5,0.1\n".repeat(20_000));
    let upload = Request::UploadTrajectory {
        name: "/data/long.csv".into(),
        csv,
    };
    let mut line = serde_json::to_vec(&upload).unwrap();
    line.push(b'\n');
    let server = TestServer::start();
    let (answer, _) = exchange(&server, &line);
    assert_eq!(
        response(&answer),
        Response::message("uploaded /data/long.csv: 160017 bytes")
    );
    let watcher = TestServer::start_with(|s| s.with_access(ehs_ctl::Access::new(vec![], None)));
    let (answer, mut stream) = exchange(&watcher, &line);
    assert!(error_of(&answer).starts_with("request longer than 4096 bytes"));
    assert!(is_closed(&mut stream));
    assert!(watcher.requests().is_empty());
}

#[test]
fn a_file_name_never_reaches_the_handler() {
    let server = TestServer::start();
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo.csv");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::S_IRWXU).unwrap();
    for name in [fifo.to_str().unwrap(), "/etc/shadow.csv", "walk.csv"] {
        let line = format!("{{\"cmd\":\"trajectory\",\"name\":\"{name}\"}}\n");
        let (answer, _) = exchange(&server, line.as_bytes());
        assert!(error_of(&answer).contains("ehsd opens no file a client names"));
    }
    assert!(server.requests().is_empty());
}

#[test]
fn a_panicking_handler_ends_only_its_connection() {
    let server = TestServer::start();
    let (line, mut stream) = exchange(&server, b"{\"cmd\":\"reload\"}\n");
    assert_eq!(
        error_of(&line),
        "internal error in ehsd (see its log); closing"
    );
    assert!(is_closed(&mut stream));
    assert!(status_works(&server));
}

#[test]
fn shutdown_returns_promptly_with_clients_open_and_removes_the_socket() {
    let mut server = TestServer::start();
    let _idle = connect(&server);
    let (ack, _stream) = open_telemetry(&server, 1);
    assert!(ack.is_ok());
    // `stop` returns (the flag is seen within a poll slice); the bound is a hang guard.
    let took = server.stop();
    assert!(took < Duration::from_secs(20), "shutdown took {took:?}");
    assert!(!server.path.exists(), "socket file left behind");
}

fn bind_error(result: Result<Server, BindError>) -> String {
    result.unwrap_err().to_string()
}

#[test]
fn socket_mode_is_0660_and_a_missing_directory_is_created() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run/ehsd/ehsd.sock");
    let server = Server::bind(&path, 0o660, None).unwrap();
    let mode = fs::metadata(&path).unwrap().permissions().mode();
    assert_eq!(mode & 0o7777, 0o660, "mode {mode:o}");
    assert_eq!(server.path(), path);
    drop(server);
    assert!(!path.exists());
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
        format!("another ehsd is already listening on {}", path.display())
    );
    // The refused bind must leave the live server's socket working.
    let shutdown = AtomicBool::new(false);
    thread::scope(|s| {
        s.spawn(|| first.serve(common::Fake::default(), &shutdown));
        let mut client = ehs_ctl::Client::connect(&path).unwrap();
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
            "{} exists and is not a socket; refusing to remove it",
            path.display()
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
