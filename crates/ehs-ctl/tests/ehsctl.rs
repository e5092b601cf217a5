//! The `ehsctl` binary against a real server with a fake daemon.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{ARM_REFUSAL, TestServer};
use ehs_ctl::Request;

fn ehsctl(socket: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ehsctl"))
        .arg("--socket")
        .arg(socket)
        .args(args)
        .env_remove("EHSD_SOCKET")
        .output()
        .unwrap()
}

fn stdout(output: &Output) -> String {
    String::from_utf8(output.stdout.clone()).unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8(output.stderr.clone()).unwrap()
}

#[test]
fn status_prints_aligned_key_value_lines() {
    let server = TestServer::start();
    let output = ehsctl(&server.path, &["status"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let text = stdout(&output);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "state:          running");
    assert!(lines.contains(&"fault:          none"));
    assert!(lines.contains(&"wakeup latency: p50 5.0  p99 12.0  p99.9 20.0  max 31.0 us"));
    assert!(lines.contains(&"angle:          10.50 deg"));
    let column = lines[0].find("running").unwrap();
    assert!(
        lines
            .iter()
            .all(|l| l.len() > column && l.as_bytes()[column - 1] == b' ')
    );
}

#[test]
fn status_json_is_the_raw_response() {
    let server = TestServer::start();
    let output = ehsctl(&server.path, &["--json", "status"]);
    assert!(output.status.success());
    let json: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    assert_eq!(json["ok"], true);
    assert_eq!(json["state"], "running");
    assert_eq!(json["wakeup_latency_us"]["p99"], 12.0);
}

#[test]
fn a_refused_request_is_one_error_line_and_exit_code_1() {
    let server = TestServer::start();
    let output = ehsctl(&server.path, &["arm"]);
    assert_eq!(output.status.code(), Some(1));
    assert_eq!(stderr(&output), format!("ehsctl: error: {ARM_REFUSAL}\n"));
    assert_eq!(stdout(&output), "");

    let output = ehsctl(&server.path, &["arm", "--json"]);
    assert_eq!(output.status.code(), Some(1));
    assert_eq!(
        stdout(&output),
        format!("{{\"ok\":false,\"error\":\"{ARM_REFUSAL}\"}}\n")
    );
}

#[test]
fn cannot_connect_when_no_daemon_runs() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("ehsd.sock");
    let output = ehsctl(&socket, &["status"]);
    assert_eq!(output.status.code(), Some(1));
    assert_eq!(
        stderr(&output),
        format!(
            "ehsctl: error: cannot connect to ehsd at {}: No such file or directory (is ehsd running?)\n",
            socket.display()
        )
    );
}

#[test]
fn the_socket_comes_from_ehsd_socket_when_not_given() {
    let server = TestServer::start();
    let output = Command::new(env!("CARGO_BIN_EXE_ehsctl"))
        .arg("estop")
        .env("EHSD_SOCKET", &server.path)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(stdout(&output), "e-stopped\n");
    assert_eq!(server.requests(), [Request::Estop]);
}

#[test]
fn relative_csv_paths_are_sent_absolute() {
    let server = TestServer::start();
    let cwd = server.dir.path();
    for args in [&["trajectory", "walk.csv"][..], &["start", "data/walk.csv"]] {
        let output = Command::new(env!("CARGO_BIN_EXE_ehsctl"))
            .arg("--socket")
            .arg(&server.path)
            .args(args)
            .current_dir(cwd)
            .output()
            .unwrap();
        assert!(output.status.success(), "{}", stderr(&output));
    }
    let absolute = |p: &str| cwd.join(p).to_str().unwrap().to_owned();
    assert_eq!(
        server.requests(),
        [
            Request::Trajectory {
                name: absolute("walk.csv")
            },
            Request::Start {
                trajectory: Some(absolute("data/walk.csv"))
            },
        ]
    );
    let output = ehsctl(&server.path, &["trajectory", "zigzag"]);
    assert_eq!(output.status.code(), Some(1));
    assert!(stderr(&output).starts_with("ehsctl: error: invalid request: unknown trajectory"));
}

#[test]
fn telemetry_prints_count_lines() {
    let server = TestServer::start();
    let output = ehsctl(
        &server.path,
        &["telemetry", "--rate", "200", "--count", "3"],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let text = stdout(&output);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    assert!(lines[0].trim_start().starts_with("t_s"));
    assert!(lines[1..].iter().all(|l| l.contains("running")));

    let output = ehsctl(&server.path, &["--json", "telemetry", "--count", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let text = stdout(&output);
    assert_eq!(text.lines().count(), 2);
    for line in text.lines() {
        let json: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(json["state"], "running");
        assert!(json.get("ok").is_none());
    }
}
