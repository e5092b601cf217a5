//! The audit trail: every operator command accepted or refused, and every e-stop (those
//! of the e-stop socket at most one a second, with a count), is logged with the
//! peer's uid; status requests are not.

mod common;

use std::io::Write;
use std::sync::{Arc, Mutex};

use common::{TestServer, connect, read_line};
use ehs_socket::Access;

/// Everything logged, as text.
#[derive(Clone, Default)]
struct Log(Arc<Mutex<Vec<u8>>>);

impl Write for Log {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(bytes);
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Log {
    fn audit_lines(&self) -> Vec<String> {
        let text = String::from_utf8(self.0.lock().unwrap().clone()).unwrap();
        text.lines()
            .filter(|l| l.contains(" audit: "))
            .map(str::to_owned)
            .collect()
    }
}

/// Sends `requests` on one connection and reads their answers.
fn session(server: &TestServer, requests: &[&str]) {
    let mut stream = connect(server);
    for request in requests {
        stream
            .write_all(format!("{{\"cmd\":\"{request}\"}}\n").as_bytes())
            .unwrap();
        read_line(&mut stream);
    }
}

#[test]
fn operator_commands_refusals_and_estops_are_logged_with_the_uid() {
    let log = Log::default();
    let writer = log.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .with_target(false)
        .without_time()
        .finish();
    tracing::subscriber::set_global_default(subscriber).unwrap();
    let uid = nix::unistd::geteuid().as_raw();

    let operators = TestServer::start();
    session(&operators, &["status", "stop", "arm", "estop"]);
    let watchers = TestServer::start_with(|s| s.with_access(Access::new(vec![], None)));
    session(&watchers, &["status", "reset"]);
    // The e-stop socket's: one line for the first, the next within a second counted.
    for _ in 0..2 {
        ehs_socket::send_estop(&watchers.path).unwrap();
    }
    watchers.fake.await_requests(3);

    let lines = log.audit_lines();
    let expect = [
        format!("uid={uid}") + &format!(" pid={}", std::process::id()) + " cmd=\"stop\"",
        "accepted".into(),
    ];
    assert!(
        lines
            .iter()
            .any(|l| expect.iter().all(|e| l.contains(e.as_str()))),
        "{lines:#?}"
    );
    let has = |cmd: &str, what: &str| {
        lines.iter().any(|l| {
            l.contains(&format!("uid={uid} "))
                && l.contains(&format!("cmd=\"{cmd}\""))
                && l.contains(what)
        })
    };
    assert!(
        has("arm", "refused by ehsd: Arm refused while faulted"),
        "{lines:#?}"
    );
    assert!(has("estop", "accepted: e-stopped"), "{lines:#?}");
    assert!(has("reset", "refused: not an operator"), "{lines:#?}");
    assert!(
        has("estop", "e-stop socket: accepted: e-stopped")
            && lines.iter().any(|l| l.contains("also=0")),
        "{lines:#?}"
    );
    assert!(
        !lines.iter().any(|l| l.contains("cmd=\"status\"")),
        "{lines:#?}"
    );
    assert_eq!(lines.len(), 5, "{lines:#?}");
}
