//! The server on a real socket: every command, bad input of every kind, stuck and
//! vanishing clients, connection caps, shutdown, and binding rules.

mod common;

use std::fs;
use std::io::Write;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::sync::atomic::AtomicBool;
use std::thread;
use std::time::{Duration, Instant};

use common::{ARM_REFUSAL, TestServer, connect, exchange, is_closed, read_line, status_works};
use ehs_ctl::{
    BindError, MAX_CLIENTS, MAX_TELEMETRY_STREAMS, Request, Response, Server, TelemetryLine,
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
            name: "/data/walk.csv".into(),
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
    assert_eq!(answers[6], Response::message("trajectory /data/walk.csv"));
    assert_eq!(server.requests(), requests);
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
fn a_silent_client_times_out_without_blocking_others() {
    let timeout = Duration::from_millis(800);
    let server = TestServer::start_with(timeout);
    let start = Instant::now();
    let mut silent = connect(&server);
    assert!(status_works(&server));
    assert!(status_works(&server));
    assert!(
        start.elapsed() < timeout,
        "others waited for the silent client"
    );
    let line = read_line(&mut silent);
    assert!(start.elapsed() >= timeout);
    assert_eq!(error_of(&line), "no complete request within 0.8 s; closing");
    assert!(is_closed(&mut silent));
}

#[test]
fn a_request_trickled_slower_than_the_timeout_is_cut_off() {
    let server = TestServer::start_with(Duration::from_millis(400));
    let mut stream = connect(&server);
    for byte in b"{\"cmd\":" {
        if stream.write_all(&[*byte]).is_err() {
            break;
        }
        thread::sleep(Duration::from_millis(100));
    }
    assert!(error_of(&read_line(&mut stream)).starts_with("no complete request"));
    assert!(server.requests().is_empty());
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
    let streams: Vec<_> = (0..MAX_TELEMETRY_STREAMS)
        .map(|_| {
            let (ack, stream) = open_telemetry(&server, 10);
            assert_eq!(ack, Response::Telemetry { rate_hz: 10 });
            stream
        })
        .collect();
    let (refused, _) = open_telemetry(&server, 10);
    assert_eq!(
        refused,
        Response::error("too many telemetry streams (4 open); try again later")
    );
    assert!(status_works(&server), "commands must still get through");
    drop(streams);
    assert!(eventually(|| open_telemetry(&server, 10).0.is_ok()));
}

#[test]
fn a_full_server_still_executes_estop_and_refuses_the_rest() {
    let server = TestServer::start_with(Duration::from_secs(10));
    let idle: Vec<_> = (0..MAX_CLIENTS).map(|_| connect(&server)).collect();
    let (busy, mut stream) = exchange(&server, b"{\"cmd\":\"status\"}\n");
    assert_eq!(
        error_of(&busy),
        "ehsd is busy (8 control connections open); try again"
    );
    assert!(is_closed(&mut stream));
    let (estop, _) = exchange(&server, b"{\"cmd\":\"estop\"}\n");
    assert_eq!(response(&estop), Response::message("e-stopped"));
    assert_eq!(server.requests(), [Request::Estop]);
    drop(idle);
    assert!(eventually(|| status_works(&server)));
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
    let took = server.stop();
    assert!(took < Duration::from_secs(1), "shutdown took {took:?}");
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
