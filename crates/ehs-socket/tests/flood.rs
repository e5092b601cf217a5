//! Floods, of the operator's own uid and of another: a request waits for its uid's turn
//! and is never refused for it; with every connection taken, a new one makes room by
//! closing the one quiet longest of the uid holding the most, never one quiet for less
//! than [`QUIET_GRACE`] and never another uid's when that uid holds fewer; the e-stop
//! socket answers whatever the control socket is doing. Timeouts run on the manual
//! clock; what the server has done is known from the order of events (an answer on
//! another connection, a request reaching the handler), never from time passing.

mod common;

use std::io::Write;
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::time::Duration;

use common::other_uid::{self, Other};
use common::{
    TestServer, connect, error_of, exchange, is_closed, is_quiet, on_manual_clock, read_line,
    response,
};
use ehs_socket::{
    Access, ESTOP_GRACE, MAX_CONNECTIONS, QUIET_GRACE, Request, Response, SocketLimits, send_estop,
};

/// Long enough that no connection of these tests reaches its idle timeout.
const IDLE: Duration = Duration::from_secs(60);
const STATUS: &[u8] = b"{\"cmd\":\"status\"}\n";
const ESTOP: &[u8] = b"{\"cmd\":\"estop\"}\n";

fn is_status(line: &str) -> bool {
    matches!(response(line), Response::Status(_))
}

/// `n` connections that send nothing, all accepted (a status answered on a connection
/// opened after them orders the test after their accept).
fn silent(server: &TestServer, n: usize) -> Vec<UnixStream> {
    (0..n).map(|_| connect(server)).collect()
}

fn uid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

#[test]
fn a_request_waits_for_its_uids_turn_and_is_never_refused_for_it() {
    let (server, clock) = on_manual_clock(IDLE, 1);
    server.fake.gate.close();
    let mut first = connect(&server);
    first
        .write_all(b"{\"cmd\":\"start\"}\n{\"cmd\":\"stop\"}\n")
        .unwrap();
    server.fake.gate.await_waiting(1);
    // The uid's one turn is taken: the next request waits, an e-stop does not.
    let mut second = connect(&server);
    second.write_all(b"{\"cmd\":\"start\"}\n").unwrap();
    second.write_all(ESTOP).unwrap();
    server.fake.await_requests(2);
    // The newest request: read (the e-stop behind it has run), waiting its turn.
    let mut newest = connect(&server);
    newest.write_all(STATUS).unwrap();
    newest.write_all(ESTOP).unwrap();
    server.fake.await_requests(3);
    // Waiting is not idle: past the idle timeout nothing is closed (an e-stop answered
    // on another connection orders the test after a turn of the loop on that clock).
    clock.advance(IDLE + Duration::from_secs(1));
    let (line, _) = exchange(&server, ESTOP);
    assert_eq!(response(&line), Response::message("e-stopped"));
    assert!(is_quiet(&newest), "answered before its turn");
    server.fake.gate.open();
    assert_eq!(response(&read_line(&mut first)), Response::done());
    assert_eq!(response(&read_line(&mut second)), Response::done());
    assert_eq!(
        response(&read_line(&mut second)),
        Response::message("e-stopped")
    );
    assert!(is_status(&read_line(&mut newest)), "never refused");
    assert_eq!(
        response(&read_line(&mut newest)),
        Response::message("e-stopped")
    );
    assert_eq!(response(&read_line(&mut first)), Response::done());
    // Turns in the order the requests waited: `first`'s stop, read with its start,
    // queued behind `second`'s start and `newest`'s status.
    let start = Request::Start { trajectory: None };
    assert_eq!(
        server.requests(),
        [
            start.clone(),
            Request::Estop,
            Request::Estop,
            Request::Estop,
            start,
            Request::Status,
            Request::Stop
        ]
    );
}

#[test]
fn when_every_connection_is_taken_the_one_quiet_longest_makes_room() {
    let (server, clock) = on_manual_clock(IDLE, 8);
    let mut flood = silent(&server, MAX_CONNECTIONS - 1);
    let (status, mut probe) = exchange(&server, STATUS);
    assert!(is_status(&status));
    clock.advance(QUIET_GRACE);
    // The oldest sends an e-stop just now: read (at once, or when its turn to make
    // room comes) and run, it keeps its connection; the next oldest makes room.
    flood[0].write_all(ESTOP).unwrap();
    let (status, _) = exchange(&server, STATUS);
    assert!(is_status(&status), "the newest request answered");
    assert_eq!(
        response(&read_line(&mut flood[0])),
        Response::message("e-stopped")
    );
    assert_eq!(
        error_of(&read_line(&mut flood[1])),
        format!(
            "closed: all {MAX_CONNECTIONS} control connections are open, {MAX_CONNECTIONS} of \
             them uid {}'s; this one, quiet longest, made room for a newer one",
            uid()
        )
    );
    assert!(is_closed(&mut flood[1]));
    probe.write_all(STATUS).unwrap();
    assert!(is_status(&read_line(&mut probe)));
    assert!(flood[2..].iter().all(is_quiet), "only one made room");
    assert!(server.requests().contains(&Request::Estop));
}

#[test]
fn a_connection_quiet_for_less_than_its_grace_is_never_closed_to_make_room() {
    let (server, clock) = on_manual_clock(IDLE, 8);
    let flood = silent(&server, MAX_CONNECTIONS - 1);
    let (status, mut probe) = exchange(&server, STATUS);
    assert!(is_status(&status));
    let mut probe_works = || {
        probe.write_all(STATUS).unwrap();
        is_status(&read_line(&mut probe))
    };
    clock.advance(QUIET_GRACE - Duration::from_millis(1));
    let busy = format!(
        "ehsd is busy: {MAX_CONNECTIONS} control connections open, none of them quiet for 100 \
         ms; try again"
    );
    let (refused, mut stream) = exchange(&server, STATUS);
    assert_eq!(error_of(&refused), busy);
    assert!(is_closed(&mut stream));
    // Refused, a connection may still e-stop.
    let (estop, mut stream) = exchange(&server, ESTOP);
    assert_eq!(response(&estop), Response::message("e-stopped"));
    assert!(is_closed(&mut stream));
    // A refused connection that sends nothing is closed when its e-stop grace runs out.
    let mut silent_refused = connect(&server);
    assert!(probe_works(), "orders the test after its accept");
    clock.advance(ESTOP_GRACE - Duration::from_millis(1));
    assert!(probe_works(), "a turn of the loop after the clock moved");
    assert!(
        is_quiet(&silent_refused),
        "refused before its grace ran out"
    );
    clock.advance(Duration::from_millis(1));
    assert!(probe_works());
    assert_eq!(error_of(&read_line(&mut silent_refused)), busy);
    assert!(is_closed(&mut silent_refused));
    assert!(flood.iter().all(is_quiet), "none of the flood was closed");
}

#[test]
fn a_flood_of_another_uid_never_touches_this_uids_connections() {
    if !other_uid::can_switch_uid() {
        return;
    }
    let (server, clock) = on_manual_clock(IDLE, 8);
    other_uid::open_to_all(server.dir.path(), &server.path);
    let mine = silent(&server, 3);
    let flood = Other::start(&format!(
        "silent {} {}",
        MAX_CONNECTIONS - 4,
        server.path.display()
    ));
    let (status, mut probe) = exchange(&server, STATUS);
    assert!(is_status(&status));
    clock.advance(QUIET_GRACE);
    // Mine are as quiet as the flood's, but the flood holds the most: each new
    // connection of mine takes room from it.
    for _ in 0..3 {
        let (status, _) = exchange(&server, STATUS);
        assert!(is_status(&status));
    }
    probe.write_all(STATUS).unwrap();
    assert!(is_status(&read_line(&mut probe)));
    assert!(mine.iter().all(is_quiet), "a connection of mine was closed");
    let (answer, _) = send_estop(&server.path).unwrap();
    assert_eq!(answer, Response::message("e-stopped"));
    drop(flood);
}

#[test]
fn with_the_flooders_connections_all_busy_a_uid_makes_room_from_its_own() {
    if !other_uid::can_switch_uid() {
        return;
    }
    let clock = common::ManualClock::new();
    let server_clock = clock.clone();
    let server = TestServer::start_with(move |server| {
        let operators = Access::new(vec![0, other_uid::NOBODY], None);
        server
            .with_clock(server_clock)
            .with_limits(SocketLimits {
                connections_per_uid: 8,
                idle_timeout: IDLE,
            })
            .with_access(operators)
    });
    server.fake.gate.close();
    other_uid::open_to_all(server.dir.path(), &server.path);
    let mut mine = silent(&server, 3);
    let flood = Other::start(&format!(
        "start {} {}",
        MAX_CONNECTIONS - 4,
        server.path.display()
    ));
    // Each of the flood's starts was read when its connection was accepted, before
    // this one: 8 are with the handler, the others wait their turn.
    let (status, _probe) = exchange(&server, STATUS);
    assert!(is_status(&status));
    server.fake.gate.await_waiting(8);
    clock.advance(QUIET_GRACE);
    let (status, _) = exchange(&server, STATUS);
    assert!(is_status(&status), "the newest request answered");
    assert_eq!(
        error_of(&read_line(&mut mine[0])),
        format!(
            "closed: all {MAX_CONNECTIONS} control connections are open, 4 of them uid {}'s; \
             this one, quiet longest, made room for a newer one",
            uid()
        )
    );
    assert!(mine[1..].iter().all(is_quiet));
    server.fake.gate.open();
    drop(flood);
}

#[test]
fn the_estop_socket_answers_with_every_connection_and_turn_taken() {
    let (server, clock) = on_manual_clock(IDLE, 1);
    server.fake.gate.close();
    let mut held = connect(&server);
    held.write_all(b"{\"cmd\":\"start\"}\n").unwrap();
    server.fake.gate.await_waiting(1);
    let _flood = silent(&server, MAX_CONNECTIONS - 2);
    let (line, _waiting) = exchange(&server, ESTOP);
    assert_eq!(response(&line), Response::message("e-stopped"));
    clock.advance(QUIET_GRACE - Duration::from_millis(1));
    let (refused, _) = exchange(&server, STATUS);
    assert!(error_of(&refused).starts_with("ehsd is busy"));
    // Junk on the e-stop socket first, from a sender that takes no answers.
    let junk = UnixDatagram::unbound().unwrap();
    junk.set_nonblocking(true).unwrap();
    let estop_path = ehs_socket::estop_socket_path(&server.path);
    for _ in 0..1000 {
        let _ = junk.send_to(b"\x00\xffnot json", &estop_path);
    }
    let (answer, raw) = send_estop(&server.path).unwrap();
    assert_eq!(answer, Response::message("e-stopped"));
    assert_eq!(
        raw,
        "{\"ok\":true,\"schema_version\":4,\"message\":\"e-stopped\"}"
    );
    let estops = server
        .requests()
        .iter()
        .filter(|r| **r == Request::Estop)
        .count();
    assert_eq!(estops, 2);
    server.fake.gate.open();
    assert_eq!(response(&read_line(&mut held)), Response::done());
}

#[test]
fn the_estop_socket_takes_nothing_but_estop() {
    let server = TestServer::start();
    let estop_path = ehs_socket::estop_socket_path(&server.path);
    let dir = tempfile::tempdir().unwrap();
    let client = UnixDatagram::bind(dir.path().join("client")).unwrap();
    client.connect(&estop_path).unwrap();
    let mut buf = [0u8; 4096];
    for (sent, expected) in [
        (
            &b"{\"cmd\":\"status\"}"[..],
            "the e-stop socket takes only {\"cmd\":\"estop\"}; send status to the control socket",
        ),
        (
            b"{\"cmd\":\"estop\",\"schema_version\":5}",
            "the client speaks socket schema_version 5",
        ),
        (&[b'x'; 5000], "request longer than 4096 bytes"),
    ] {
        client.send(sent).unwrap();
        let n = client.recv(&mut buf).unwrap();
        let line = std::str::from_utf8(&buf[..n]).unwrap().trim_end();
        assert!(error_of(line).starts_with(expected), "{line}");
    }
    client.send(ESTOP).unwrap();
    let n = client.recv(&mut buf).unwrap();
    let line = std::str::from_utf8(&buf[..n]).unwrap().trim_end();
    assert_eq!(response(line), Response::message("e-stopped"));
    assert_eq!(server.requests(), [Request::Estop]);
}
