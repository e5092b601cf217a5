//! The `ehsd` binary end to end on the sim backend, driven through its control socket:
//! arm and start, reloads (invalid, then a gain change) while running, e-stop, reset,
//! a reload of limits while disabled, and a clean SIGTERM stop.

mod rig;

use std::path::Path;
use std::process::Command;

use ehs_socket::{Request, Response};
use rig::process::{Daemon, status_when};

/// Control periods the daemon runs the trajectory before the reloads (0.5 s at 1 kHz).
const RUN_CYCLES: u64 = 500;
/// `--duration` of the timed run, s, and its control period (the default `[realtime]
/// period_s`).
const TIMED_S: f64 = 3.0;
const PERIOD_S: f64 = 1e-3;

/// A config for the sim backend in `dir`, with its telemetry CSV there. Deadline faults
/// are relaxed: these tests are about the socket and reloads, and a shared machine
/// stalls for milliseconds at times (the deadline fault itself is tested in the core's
/// tests).
fn config(dir: &Path, extra: &str) -> String {
    format!(
        r#"[plant]
dead_time_s = 0.1

[reference]
trajectory = "sine"
blend_s = 0.5

[bus]
backend = "sim"

[safety]
black_box_dir = "{bb}"

[realtime]
on_gate_failure = "degraded"
max_consecutive_overruns = 1000

[telemetry]
csv_path = "{csv}"

[daemon]
socket_path = "{sock}"
{extra}
"#,
        bb = dir.join("blackbox").display(),
        sock = dir.join("ehsd.sock").display(),
        csv = dir.join("telemetry.csv").display(),
    )
}

/// The lengths, in cycles, of the runs of consecutive `state` rows in the telemetry CSV.
fn runs_of(csv: &str, state: &str) -> Vec<u64> {
    let mut runs = Vec::new();
    let mut current: Option<(u64, u64)> = None;
    for line in csv.lines().skip(1) {
        let mut fields = line.split(',');
        let cycle: u64 = fields.next().and_then(|c| c.parse().ok()).expect("cycle");
        let is = fields.nth(1) == Some(state);
        current = match (current, is) {
            (Some((first, _)), true) => Some((first, cycle)),
            (None, true) => Some((cycle, cycle)),
            (Some((first, last)), false) => {
                runs.push(last - first + 1);
                None
            }
            (None, false) => None,
        };
    }
    runs.extend(current.map(|(first, last)| last - first + 1));
    runs
}

#[test]
fn runs_reloads_estops_and_stops_through_its_socket() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("ehsd.toml");
    std::fs::write(&cfg, config(dir.path(), "")).unwrap();
    let d = Daemon::start(&cfg, dir.path().join("ehsd.sock"));
    assert_eq!(d.wait_state("disabled").state, "disabled");

    d.ok(Request::Arm);
    d.wait_state("armed");
    d.ok(Request::Start { trajectory: None });
    let started = d.wait_state("running");
    // The trajectory runs for RUN_CYCLES periods by the loop's own count, however slow
    // the machine is.
    let running = status_when(&d.socket, |s| s.cycles >= started.cycles + RUN_CYCLES);
    assert_eq!(running.state, "running", "{running:?}");
    assert!(running.current_ma.abs() > 0.0, "{running:?}");

    // An invalid file is rejected with its line; the daemon keeps running on the old one.
    std::fs::write(
        &cfg,
        config(dir.path(), "").replace("dead_time_s = 0.1", "dead_time_s = -1"),
    )
    .unwrap();
    match d.request(Request::Reload) {
        Response::Error(e) => assert!(
            e.contains("ehsd.toml:2:") && e.contains("dead_time_s"),
            "{e}"
        ),
        other => panic!("invalid config accepted: {other:?}"),
    }
    assert_eq!(d.status().state, "running");

    // A gain change is applied while running.
    std::fs::write(
        &cfg,
        config(
            dir.path(),
            "[controller.smc]\nlambda1 = 1600.0\nlambda2 = 80.0\n",
        ),
    )
    .unwrap();
    d.ok(Request::Reload);
    let after = d.status();
    assert_eq!(after.state, "running");
    assert!(after.last_reload.is_some());

    // A change that is unsafe while running is refused.
    std::fs::write(
        &cfg,
        config(dir.path(), "[limits]\nvelocity_max_rad_s = 4.0\n"),
    )
    .unwrap();
    assert!(!d.request(Request::Reload).is_ok());

    d.ok(Request::Estop);
    let stopped = d.wait_state("e-stopped");
    assert_eq!(stopped.current_ma, 0.0);
    assert_eq!(stopped.fault.map(|f| f.code), Some(401));
    assert!(
        !d.request(Request::Start { trajectory: None }).is_ok(),
        "start while e-stopped"
    );
    d.ok(Request::Reset);
    let reset = d.wait_state("disabled");
    assert_eq!(reset.current_ma, 0.0);

    // While disabled, [limits] and [safety] reload, and take effect: arming now needs
    // 1000 valid frames (1000 periods) instead of 100.
    std::fs::write(
        &cfg,
        config(dir.path(), "[limits]\nvelocity_max_rad_s = 4.0\n")
            .replace("[safety]\n", "[safety]\narm_valid_frames = 1000\n"),
    )
    .unwrap();
    d.ok(Request::Reload);
    d.ok(Request::Arm);
    d.wait_state("armed");

    let exit = d.terminate();
    assert!(exit.success(), "{exit:?}");
    assert!(!dir.path().join("ehsd.sock").exists(), "socket left behind");
    // The telemetry shows both armings: the default's 100 frames, then the reloaded
    // 1000 (plus the wait for the joint to report itself clear after the e-stop).
    let csv = std::fs::read_to_string(dir.path().join("telemetry.csv")).unwrap();
    let arming = runs_of(&csv, "arming");
    assert_eq!(arming.len(), 2, "{arming:?}");
    assert!((90..200).contains(&arming[0]), "{arming:?}");
    assert!(
        (990..1100).contains(&arming[1]),
        "the new arm_valid_frames applies: {arming:?}"
    );
}

#[test]
fn a_bad_config_is_a_one_line_error_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[controller]\nkind = \"smc-sp\"\nperiod = 0.001\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ehsd"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err
        .lines()
        .find(|l| l.starts_with("ehsd: error:"))
        .expect("error line");
    assert!(
        line.contains("bad.toml:3:") && line.contains("unknown field `period`"),
        "{line}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn a_timed_run_writes_its_summary_and_plots_into_new_directories() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("ehsd.toml");
    std::fs::write(&cfg, config(dir.path(), "")).unwrap();
    let summary = dir.path().join("new/dir/summary.json");
    let plots = dir.path().join("plots");
    let out = Command::new(env!("CARGO_BIN_EXE_ehsd"))
        .arg("--config")
        .arg(&cfg)
        .args(["--duration", &TIMED_S.to_string(), "--summary"])
        .arg(&summary)
        .arg("--plots")
        .arg(&plots)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    assert_eq!(s["final_state"], "disabled", "{s}");
    // The run lasted its duration on the loop's own schedule: the periods it ran plus
    // the deadlines it skipped (a busy machine makes it skip, never end early).
    let scheduled = s["cycles"].as_u64().unwrap() + s["missed_deadlines"].as_u64().unwrap();
    assert!(scheduled as f64 >= TIMED_S / PERIOD_S, "{s}");
    assert!(s["rmse_deg"].as_f64().is_some_and(|e| e < 0.1), "{s}");
    // The summary is printed too.
    assert!(String::from_utf8_lossy(&out.stdout).contains("\"rmse_deg\""));
    assert!(plots.join("ehsd-run.png").exists() && plots.join("ehsd-run.svg").exists());
}
