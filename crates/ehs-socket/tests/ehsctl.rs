//! The `ehsctl` binary against a real server with a fake daemon.

mod common;

use std::io::{Read, Write};
use std::os::unix::net::UnixListener;
use std::path::Path;
use std::process::{Command, Output};

use common::{ARM_REFUSAL, TestServer};
use ehs_socket::Request;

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
        format!("{{\"ok\":false,\"schema_version\":4,\"error\":\"{ARM_REFUSAL}\"}}\n")
    );
}

#[test]
fn cannot_connect_when_no_daemon_runs() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("ehsd.sock");
    let output = ehsctl(&socket, &["status"]);
    assert_eq!(output.status.code(), Some(1));
    let err = stderr(&output);
    assert!(
        err.starts_with(&format!(
            "ehsctl: error: cannot connect to ehsd at {}: No such file or directory (is ehsd running?). This path came from --socket;",
            socket.display()
        )),
        "{err}"
    );
    for way in [
        "--socket PATH",
        "--config FILE",
        "$EHSD_SOCKET",
        "/run/ehsd/ehsd.sock",
    ] {
        assert!(err.contains(way), "{err}");
    }
    assert_eq!(err.lines().count(), 1, "{err}");
}

#[test]
fn the_socket_comes_from_the_configs_socket_path_relative_to_the_working_directory() {
    let server = TestServer::start();
    let dir = server.path.parent().unwrap();
    let name = server.path.file_name().unwrap().to_string_lossy();
    std::fs::write(
        dir.join("sim.toml"),
        format!("[bus]\nbackend = \"sim\"\n[daemon]\nsocket_path = \"{name}\"\n"),
    )
    .unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_ehsctl"))
        .current_dir(dir)
        .args(["--config", "sim.toml", "status"])
        .env("EHSD_SOCKET", "/nonexistent/other.sock")
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(stdout(&output).contains("state:"), "{}", stdout(&output));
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
fn a_csv_file_is_read_by_ehsctl_and_uploaded() {
    let server = TestServer::start();
    let cwd = server.dir.path();
    let csv = "time_s,angle_rad\n0,0\n1,0.1\n";
    std::fs::create_dir(cwd.join("data")).unwrap();
    std::fs::write(cwd.join("walk.csv"), csv).unwrap();
    std::fs::write(cwd.join("data/walk.csv"), csv).unwrap();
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
    let upload = |p: &str| Request::UploadTrajectory {
        name: absolute(p),
        csv: csv.into(),
        joint: None,
    };
    assert_eq!(
        server.requests(),
        [
            upload("walk.csv"),
            upload("data/walk.csv"),
            Request::Start { trajectory: None },
        ]
    );
    let output = ehsctl(&server.path, &["trajectory", "zigzag"]);
    assert_eq!(output.status.code(), Some(1));
    assert!(stderr(&output).starts_with("ehsctl: error: invalid request: unknown trajectory"));
    let output = ehsctl(&server.path, &["trajectory", "/nonexistent/walk.csv"]);
    assert_eq!(
        stderr(&output),
        "ehsctl: error: cannot open the trajectory file /nonexistent/walk.csv: No such file or directory\n"
    );
}

#[test]
fn start_excitation_selects_the_built_in_excitation() {
    let server = TestServer::start();
    let output = ehsctl(&server.path, &["start", "excitation"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(
        server.requests(),
        [Request::Start {
            trajectory: Some("excitation".into())
        }]
    );
}

/// A one-shot daemon that answers the first request with `answer` (a raw line).
fn answering(answer: &'static str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("raw.sock");
    let listener = UnixListener::bind(&path).unwrap();
    std::thread::spawn(move || {
        let (mut stream, _) = listener.accept().unwrap();
        let mut byte = [0u8; 1];
        while stream
            .read(&mut byte)
            .is_ok_and(|n| n == 1 && byte[0] != b'\n')
        {}
        stream.write_all(answer.as_bytes()).unwrap();
    });
    (dir, path)
}

#[test]
fn control_characters_in_replies_never_reach_the_terminal() {
    let no_raw = |text: &str| !text.chars().any(|c| c.is_control() && c != '\n');
    // ESC and a newline escaped in the JSON, a raw C1 CSI (legal raw in JSON strings).
    let error =
        "{\"ok\":false,\"schema_version\":4,\"error\":\"\\u001b[2Jgone\\nstate: ok\u{9b}\"}\n";
    let (_dir, path) = answering(error);
    let output = ehsctl(&path, &["arm"]);
    let text = stderr(&output);
    assert_eq!(text, "ehsctl: error: \\x1b[2Jgone\\x0astate: ok\\u{9b}\n");
    let (_dir, path) = answering(error);
    let output = ehsctl(&path, &["--json", "arm"]);
    assert!(no_raw(&stdout(&output)), "{:?}", stdout(&output));
    let json: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    assert_eq!(json["error"], "\u{1b}[2Jgone\nstate: ok\u{9b}");

    let message = "{\"ok\":true,\"schema_version\":4,\"message\":\"\\u0007ding\"}\n";
    let (_dir, path) = answering(message);
    assert_eq!(stdout(&ehsctl(&path, &["stop"])), "\\x07ding\n");
}

#[test]
fn a_daemon_of_another_schema_is_named_with_both_versions() {
    let (_dir, path) = answering("{\"ok\":true}\n");
    let output = ehsctl(&path, &["status"]);
    assert_eq!(output.status.code(), Some(1));
    assert_eq!(
        stderr(&output),
        "ehsctl: error: ehsd speaks socket schema_version 1 (it sends none), this ehsctl speaks 4: use the ehsctl built with this ehsd\n"
    );
}

#[test]
fn a_non_operator_is_told_who_may() {
    let server = TestServer::start_with(|s| s.with_access(ehs_socket::Access::new(vec![], None)));
    let output = ehsctl(&server.path, &["reset"]);
    assert_eq!(output.status.code(), Some(1));
    let uid = nix::unistd::geteuid();
    assert_eq!(
        stderr(&output),
        format!("ehsctl: error: reset is for operators (nobody); uid {uid} is not one\n")
    );
    assert!(ehsctl(&server.path, &["estop"]).status.success());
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

#[test]
fn estop_uses_the_control_socket_when_there_is_no_estop_socket_and_resends_if_cut_off() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.sock");
    let listener = UnixListener::bind(&path).unwrap();
    let daemon = std::thread::spawn(move || {
        let mut lines = Vec::new();
        // The first connection is closed without an answer, its line unread or read.
        for answer in [
            None,
            Some("{\"ok\":true,\"schema_version\":4,\"message\":\"stopped\"}\n"),
        ] {
            let (mut stream, _) = listener.accept().unwrap();
            let mut line = Vec::new();
            let mut byte = [0u8; 1];
            while stream
                .read(&mut byte)
                .is_ok_and(|n| n == 1 && byte[0] != b'\n')
            {
                line.push(byte[0]);
            }
            lines.push(String::from_utf8(line).unwrap());
            if let Some(answer) = answer {
                stream.write_all(answer.as_bytes()).unwrap();
            }
        }
        lines
    });
    let output = ehsctl(&path, &["estop"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(stdout(&output), "stopped\n");
    let estop = "{\"cmd\":\"estop\",\"schema_version\":4}";
    assert_eq!(daemon.join().unwrap(), [estop, estop]);
}

#[test]
fn a_fake_daemon_of_another_user_cannot_confirm_an_estop() {
    if !common::other_uid::can_switch_uid() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    std::fs::set_permissions(
        dir.path(),
        std::os::unix::fs::PermissionsExt::from_mode(0o1777),
    )
    .unwrap();
    let path = dir.path().join("ehsd.sock");
    let _fake = common::other_uid::Other::start(&format!("fake {}", path.display()));
    let nobody = common::other_uid::NOBODY;
    for (args, socket) in [
        (&["estop"][..], ehs_socket::estop_socket_path(&path)),
        (&["status"], path.clone()),
    ] {
        // The fake answers everything with "e-stop requested: valve de-energised".
        let output = ehsctl(&path, args);
        assert_eq!(output.status.code(), Some(1), "{args:?}");
        assert_eq!(stdout(&output), "", "a forged answer was printed");
        let text = stderr(&output);
        assert!(
            text.starts_with(&format!(
                "ehsctl: error: refusing to trust {}: it is served by uid {nobody} (pid ",
                socket.display()
            )),
            "{text}"
        );
        assert!(
            text.contains(&format!(
                "({} is writable by others (mode 1777))",
                dir.path().display()
            )),
            "{text}"
        );
    }
    let output = ehsctl(&path, &["estop"]);
    assert!(stderr(&output).ends_with("; the e-stop is not confirmed\n"));
}
