//! Reloads are all or nothing (the `ehsd` binary on the sim backend, through its socket):
//! a refused reload leaves the limits in force and the configuration's checksum as they
//! were, a change of a key that needs a restart refuses the whole reload naming the key,
//! and an applied one shows its limits and checksum in `status`. Also: the daemon starts
//! in an empty working directory (a fresh clone has no `out/`).

mod rig;

use std::path::Path;
use std::process::Command;

use ehs_socket::{Request, Response};
use rig::process::Daemon;

fn config(dir: &Path, extra_limits: &str, trajectory: &str, daemon_extra: &str) -> String {
    format!(
        "[reference]\ntrajectory = \"{trajectory}\"\n\
         [bus]\nbackend = \"sim\"\n\
         [limits]\n{extra_limits}\n\
         [safety]\nblack_box_dir = \"{bb}\"\n\
         [realtime]\non_gate_failure = \"degraded\"\nmax_consecutive_overruns = 1000\n\
         [daemon]\nsocket_path = \"{sock}\"\n{daemon_extra}\n",
        bb = dir.join("blackbox").display(),
        sock = dir.join("ehsd.sock").display(),
    )
}

fn refused(d: &Daemon) -> String {
    match d.request(Request::Reload) {
        Response::Error(e) => e,
        other => panic!("reload accepted: {other:?}"),
    }
}

#[test]
fn a_refused_reload_leaves_the_limits_and_checksum_in_force_and_names_restart_keys() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("ehsd.toml");
    let good = config(dir.path(), "", "sine", "");
    std::fs::write(&cfg, &good).unwrap();
    let d = Daemon::start(&cfg, dir.path().join("ehsd.sock"));
    let before = d.wait_state("disabled");
    assert_eq!(before.config_sha256, ehs_mcap::sha256_hex(good.as_bytes()));
    let limits = before.limits.expect("status shows the limits");
    assert_eq!(limits.velocity_max_rad_s, 5.0);

    // Tight limits with a trajectory that leaves the soft band: refused as a whole, the
    // tight limits are not applied either.
    let outside = dir.path().join("outside.csv");
    let mut csv = String::from("time_s,angle_rad\n");
    for i in 0..=400 {
        let angle = 1.4 * f64::from(i.min(200)) / 200.0;
        csv.push_str(&format!("{:.2},{angle:.5}\n", f64::from(i) * 0.01));
    }
    std::fs::write(&outside, csv).unwrap();
    std::fs::write(
        &cfg,
        config(
            dir.path(),
            "velocity_max_rad_s = 0.2",
            &outside.display().to_string(),
            "",
        ),
    )
    .unwrap();
    let e = refused(&d);
    assert!(e.contains("nothing applied"), "{e}");
    let after = d.status();
    assert_eq!(
        after.limits,
        Some(limits),
        "a refused reload changed the limits"
    );
    assert_eq!(after.config_sha256, before.config_sha256);

    // Keys that only a restart applies refuse the reload, each named.
    for (extra, key) in [
        ("operator_group = \"wheel\"", "[daemon] operator_group"),
        (
            "socket_connections_per_uid = 3",
            "[daemon] socket_connections_per_uid",
        ),
    ] {
        std::fs::write(&cfg, config(dir.path(), "", "sine", extra)).unwrap();
        let e = refused(&d);
        assert!(e.contains(key) && e.contains("restart"), "{e}");
        assert_eq!(d.status().config_sha256, before.config_sha256);
    }
    let moved = good.replace("ehsd.sock", "other.sock");
    std::fs::write(&cfg, &moved).unwrap();
    let e = refused(&d);
    assert!(e.contains("[daemon] socket_path"), "{e}");

    // The good file again changes nothing; new limits apply and show.
    std::fs::write(&cfg, &good).unwrap();
    assert!(d.request(Request::Reload).is_ok());
    assert_eq!(d.status().limits, Some(limits));
    let slower = config(dir.path(), "velocity_max_rad_s = 4.0", "sine", "");
    std::fs::write(&cfg, &slower).unwrap();
    assert!(d.request(Request::Reload).is_ok());
    let applied = d.status();
    assert_eq!(applied.limits.map(|l| l.velocity_max_rad_s), Some(4.0));
    assert_eq!(
        applied.config_sha256,
        ehs_mcap::sha256_hex(slower.as_bytes())
    );
    assert!(d.terminate().success());
}

#[test]
fn the_daemon_starts_in_an_empty_working_directory_and_creates_its_directories() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::fs::read_to_string(rig::process::shipped("sim.toml")).unwrap();
    std::fs::write(dir.path().join("sim.toml"), shipped).unwrap();
    assert!(!dir.path().join("out").exists());
    let out = Command::new(env!("CARGO_BIN_EXE_ehsd"))
        .current_dir(dir.path())
        .args(["--config", "sim.toml", "--duration", "1"])
        .env_remove("JOURNAL_STREAM")
        .env("RUST_LOG", "info")
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {log}", out.status);
    assert!(dir.path().join("out").is_dir());
    assert!(log.contains("created the directory out"), "{log}");
}

#[test]
fn a_bad_duration_is_a_usage_error() {
    for bad in ["nan", "-1", "1e9", "0", "ten"] {
        let out = Command::new(env!("CARGO_BIN_EXE_ehsd"))
            .args(["--config", "/nonexistent.toml", "--duration", bad])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "--duration {bad}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--duration"), "{err}");
    }
}

#[test]
fn a_live_socket_that_is_not_this_daemons_refuses_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("ehsd.toml");
    std::fs::write(&cfg, config(dir.path(), "", "sine", "")).unwrap();
    // Someone else listens at the socket path.
    let _other = std::os::unix::net::UnixListener::bind(dir.path().join("ehsd.sock")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ehsd"))
        .arg("--config")
        .arg(&cfg)
        .env_remove("JOURNAL_STREAM")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{err}");
    assert!(
        err.contains("live socket") && err.contains("socket_path"),
        "{err}"
    );
}
