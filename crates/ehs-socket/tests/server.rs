//! The server on a real socket: every command, bad input of every kind, stuck and
//! vanishing clients, telemetry streams, shutdown (floods: `tests/flood.rs`; binding:
//! `tests/bind.rs`). Timeouts run on an injected clock; that a connection is served
//! without waiting for another is shown by the order of events, never by how long
//! something took.

mod common;

use std::io::Write;
use std::os::unix::net::UnixStream;
use std::thread;
use std::time::{Duration, Instant};

use common::{
    ARM_REFUSAL, TestServer, connect, error_of, exchange, is_closed, is_quiet, on_manual_clock,
    read_line, response, status_works,
};
use ehs_socket::{MAX_TELEMETRY_STREAMS_PER_UID, Request, Response, TelemetryLine};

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
            joint: None,
        },
        Request::UploadTrajectory {
            name: "/data/walk.csv".into(),
            csv: "time_s,angle_rad\n0,0\n1,0.1\n".into(),
            joint: None,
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
    server.fake.gate.await_waiting(1);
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
    server.fake.await_requests(2);
    server.fake.gate.await_waiting(1);
    assert!(server.requests().contains(&Request::Estop));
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
    assert_eq!(samples[0].state.name(), "running");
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
fn a_stream_of_a_joint_the_daemon_does_not_drive_is_refused_with_its_reason() {
    let server = TestServer::start();
    let (line, mut stream) = exchange(&server, b"{\"cmd\":\"telemetry\",\"joint\":\"hip\"}\n");
    assert_eq!(response(&line), Response::Telemetry { rate_hz: 50 });
    serde_json::from_str::<TelemetryLine>(&read_line(&mut stream)).unwrap();
    drop(stream);
    for _ in 0..=MAX_TELEMETRY_STREAMS_PER_UID {
        let (line, _) = exchange(&server, b"{\"cmd\":\"telemetry\",\"joint\":\"knee\"}\n");
        // Each refusal gives its stream slot back: never "too many streams".
        assert_eq!(
            response(&line),
            Response::error("no joint 'knee' (joints: hip)")
        );
    }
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
fn a_non_operator_may_watch_and_estop_but_not_command() {
    let uid = nix::unistd::geteuid();
    let server = TestServer::start_with(|s| s.with_access(ehs_socket::Access::new(vec![], None)));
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

    let operators = TestServer::start_with(|s| {
        s.with_access(ehs_socket::Access::new(vec![uid.as_raw()], None))
    });
    let (arm, _) = exchange(&operators, b"{\"cmd\":\"arm\"}\n");
    assert_eq!(error_of(&arm), ARM_REFUSAL, "reached the handler");
}

#[test]
fn only_an_operator_may_send_a_long_upload() {
    let csv = format!("time_s,angle_rad\n{}", "0.5,0.1\n".repeat(20_000));
    let upload = Request::UploadTrajectory {
        name: "/data/long.csv".into(),
        csv,
        joint: None,
    };
    let mut line = serde_json::to_vec(&upload).unwrap();
    line.push(b'\n');
    let server = TestServer::start();
    let (answer, _) = exchange(&server, &line);
    assert_eq!(
        response(&answer),
        Response::message("uploaded /data/long.csv: 160017 bytes")
    );
    let watcher = TestServer::start_with(|s| s.with_access(ehs_socket::Access::new(vec![], None)));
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
