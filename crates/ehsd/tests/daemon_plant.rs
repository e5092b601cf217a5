//! The `ehsd` binary on a simulated joint that is not its model (`[sim] plant_file`):
//! timed runs of the gait with their summary, the telemetry CSV and the status over the
//! socket (the estimates, the dead-time warnings), a reversed valve that trips, and the
//! one-line errors for a bad plant file. What is asserted does not depend on how fast
//! the machine is: the joint runs on simulated time (one period per cycle), and each run
//! lasts until the daemon's own status shows what the test needs (a count of cycles, a
//! fault), not for an amount of wall time.

mod rig;

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};

use rig::process::{ehsd, shipped, status_when};

/// A sim-backend config in `dir` running the gait on the joint of `plant_file`, with
/// `extra` lines in `[sim]`. Deadline faults are relaxed as in `config/sim.toml`.
fn config(dir: &Path, plant_file: &Path, extra: &str) -> PathBuf {
    let text = format!(
        r#"[plant]
dead_time_s = 0.1

[reference]
trajectory = "gait"

[bus]
backend = "sim"

[safety]
black_box_dir = "{dir}/blackbox"

[realtime]
on_gate_failure = "degraded"
max_consecutive_overruns = 1000

[telemetry]
csv_path = "{dir}/telemetry.csv"

[daemon]
socket_path = "{dir}/ehsd.sock"

[sim]
plant_file = "{plant}"
{extra}
"#,
        dir = dir.display(),
        plant = plant_file.display(),
    );
    let path = dir.join("ehsd.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The `--duration` of a run, s: a bound never reached (each test ends its run).
const RUN_BOUND_S: f64 = 600.0;

/// `ehsd --config CONFIG --duration RUN_BOUND_S --summary DIR/summary.json`, started: it
/// arms and runs the configured trajectory by itself.
fn timed_run(config: &Path) -> Child {
    let summary = config.with_file_name("summary.json");
    ehsd(
        config,
        &["--duration", &RUN_BOUND_S.to_string(), "--summary"],
    )
    .arg(&summary)
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .expect("ehsd starts")
}

/// Lets the run go on until it has run `cycles` control periods (by its status), then
/// ends it with SIGTERM (it stops the joint and writes its summary).
fn stop_after(run: &Child, socket: &Path, cycles: u64) {
    status_when(socket, |s| s.cycles >= cycles);
    stop(run);
}

/// SIGTERM to the run.
fn stop(run: &Child) {
    let pid = nix::unistd::Pid::from_raw(i32::try_from(run.id()).expect("pid"));
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).expect("signal ehsd");
}

/// Waits for the run to end with the exit status `code` (0: clean; 3: ended with a
/// latched fault, `ehsd::supervisor::exit::FAULTED`): its summary and its log.
fn finish(mut child: Child, config: &Path, code: i32) -> (serde_json::Value, String) {
    let mut log = String::new();
    if let Some(mut stderr) = child.stderr.take() {
        stderr.read_to_string(&mut log).unwrap();
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(code), "{status:?}\n{log}");
    let summary = std::fs::read(config.with_file_name("summary.json")).unwrap();
    (serde_json::from_slice(&summary).unwrap(), log)
}

#[test]
fn the_mismatched_plant_file_tracks_the_gait_and_reports_its_estimates() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), &shipped("sim-mismatched-plant.toml"), "");
    let run = timed_run(&cfg);
    let socket = dir.path().join("ehsd.sock");
    let s = status_when(&socket, |s| {
        s.state == "running" && s.estimates.dead_time_s > 0.1
    });
    assert_eq!(s.estimates.dead_time_s, 0.107, "{s:?}");
    assert!(
        s.divergence_deg.is_finite() && s.warnings.is_empty(),
        "{s:?}"
    );
    // 4 s of the gait on the joint's clock.
    stop_after(&run, &socket, 4000);
    let (summary, log) = finish(run, &cfg, 0);
    assert_eq!(summary["final_state"], "disabled", "{summary}");
    assert_eq!(summary["faults"], serde_json::json!([]), "{summary}");
    assert!(
        summary["rmse_deg"].as_f64().is_some_and(|e| e < 0.1),
        "{summary}"
    );
    assert_eq!(summary["estimates"]["dead_time_s"], 0.107, "{summary}");
    let gain = summary["estimates"]["flow_gain_ratio"].as_f64().unwrap();
    assert!((gain - 0.8).abs() < 0.05, "{summary}");
    assert_eq!(summary["warnings"], serde_json::json!([]), "{summary}");
    assert!(!log.contains("W201") && !log.contains("W202"), "{log}");
    // The telemetry CSV carries the estimates and the divergence, with units.
    let csv = std::fs::read_to_string(dir.path().join("telemetry.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (dead_time, divergence) = (col("dead_time_est_s"), col("divergence_rad"));
    let last_running = csv
        .lines()
        .rev()
        .find(|l| l.split(',').nth(2) == Some("running"))
        .expect("running rows");
    let fields: Vec<&str> = last_running.split(',').collect();
    assert_eq!(fields.len(), header.len());
    assert_eq!(fields[dead_time], "0.107000", "{last_running}");
    assert!(
        fields[divergence]
            .parse::<f64>()
            .is_ok_and(|d| d.abs() < 0.05)
    );
}

#[test]
fn a_dead_time_beyond_the_band_is_a_warning_in_the_log_the_status_and_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let plant = dir.path().join("slow-plant.toml");
    let text = std::fs::read_to_string(shipped("sim-mismatched-plant.toml")).unwrap();
    std::fs::write(
        &plant,
        text.replace("dead_time_s = 0.107", "dead_time_s = 0.116"),
    )
    .unwrap();
    let cfg = config(dir.path(), &plant, "");
    let run = timed_run(&cfg);
    let socket = dir.path().join("ehsd.sock");
    let s = status_when(&socket, |s| s.warnings.len() == 2);
    let codes: Vec<u16> = s.warnings.iter().map(|w| w.code).collect();
    assert_eq!(codes, [201, 202], "{s:?}");
    assert!(
        s.estimates.dead_time_at_limit && s.state == "running",
        "{s:?}"
    );
    // 5 s of the gait on the joint's clock.
    stop_after(&run, &socket, 5000);
    let (summary, log) = finish(run, &cfg, 0);
    // A warning, not a trip; each logged once with its code.
    assert_eq!(summary["final_state"], "disabled", "{summary}");
    assert_eq!(summary["faults"], serde_json::json!([]), "{summary}");
    let raised: Vec<u64> = summary["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["code"].as_u64().unwrap())
        .collect();
    assert_eq!(raised.len(), 2, "{summary}");
    assert_eq!(log.matches("W201 DeadTimeOutsideBand").count(), 1, "{log}");
    assert_eq!(
        log.matches("W202 DeadTimeAtSearchLimit").count(),
        1,
        "{log}"
    );
}

#[test]
fn a_reversed_valve_trips_the_daemon_and_is_logged_with_its_code() {
    let dir = tempfile::tempdir().unwrap();
    let extra = "reversed_valve_after_s = 3.0";
    let cfg = config(dir.path(), &shipped("sim-mismatched-plant.toml"), extra);
    let run = timed_run(&cfg);
    let socket = dir.path().join("ehsd.sock");
    status_when(&socket, |s| s.state == "faulted");
    stop(&run);
    let (summary, log) = finish(run, &cfg, 3);
    assert_eq!(summary["final_state"], "faulted", "{summary}");
    let fault = &summary["faults"][0];
    let t_s = fault["t_s"].as_f64().unwrap();
    // Simulated time since the daemon started, as the injection's.
    assert!((3.0..3.5).contains(&t_s), "{summary}");
    let code = fault["code"].as_u64().unwrap();
    assert!([202, 204, 304].contains(&code), "{summary}");
    assert!(log.contains(&format!("E{code} ")), "{log}");
    // The black box of the trip, with the estimates.
    let boxes: Vec<_> = std::fs::read_dir(dir.path().join("blackbox"))
        .unwrap()
        .collect();
    assert_eq!(boxes.len(), 1);
}

/// `ehsd --config CONFIG`, which must refuse to start: its error line.
fn refused(config: &Path) -> String {
    let out: Output = ehsd(config, &[]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    err.lines()
        .find(|l| l.starts_with("ehsd: error:"))
        .expect("error line")
        .to_owned()
}

#[test]
fn a_bad_plant_file_is_a_one_line_error_naming_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere.toml");
    let line = refused(&config(dir.path(), &missing, ""));
    assert!(
        line.contains("ehsd.toml:24:14: [sim] plant_file: "),
        "{line}"
    );
    assert!(line.contains("nowhere.toml: cannot read"), "{line}");
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        "[plant]\nrated_current = 0.02\ncurrent_limit = 0.02\n",
    )
    .unwrap();
    let line = refused(&config(dir.path(), &bad, ""));
    assert!(
        line.contains("bad.toml: [plant] rated_current must equal"),
        "{line}"
    );
}
