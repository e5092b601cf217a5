//! The reference Python reader (`pip install mcap`) on a complete recording and on one
//! killed while writing: an independent check of the files. Missing python3 or the
//! package fails the test (`cargo xtask ci` installs it).

use std::path::Path;
use std::process::Command;

use ehs_mcap::{Options, Recorder, log_time_ns};
use serde_json::Value;

use crate::run::{self, STATES, SharedFile};

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_mcap.py");
const INSTALL: &str = "needs python3 with the mcap package: `python3 -m pip install mcap`";

/// Runs the script on `file`; its report.
fn python_read(file: &Path, args: &[&str]) -> (bool, Value) {
    let output = Command::new("python3")
        .arg(SCRIPT)
        .arg(file)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}): {INSTALL}"));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !stderr.contains("ModuleNotFoundError"),
        "{INSTALL}\n{stderr}"
    );
    let report = serde_json::from_slice(&output.stdout)
        .unwrap_or_else(|e| panic!("no report from {SCRIPT} ({e}): {stderr}"));
    (output.status.success(), report)
}

#[test]
fn the_reference_python_reader_decodes_a_run_and_recovers_a_killed_one() {
    let dir = tempfile::tempdir().unwrap();
    let file = SharedFile::default();
    let mut r = Recorder::new(file.clone(), Options::default()).unwrap();
    let mut killed = None;
    let (channels, _) = run::record(&mut r, "", 5_000, |cycle, written| {
        if cycle == 3_499 {
            killed = Some((written.telemetry, file.snapshot()));
        }
    });
    let end = log_time_ns(5.0);
    r.write(&channels.latency, end, &run::latency(5_000))
        .unwrap();
    r.finish().unwrap();
    let complete = dir.path().join("run.mcap");
    std::fs::write(&complete, file.snapshot()).unwrap();

    let (ok, report) = python_read(&complete, &["--min-telemetry", "5000", "--require-config"]);
    assert!(ok, "{report:#}");
    assert_eq!(report["messages"]["/telemetry"], 5_000);
    assert_eq!(report["messages"]["/events"], STATES.len());
    assert_eq!(report["messages"]["/latency"], 1);
    assert_eq!(report["undecodable"], 0);
    assert_eq!(report["stopped"], Value::Null);
    let states: Vec<&str> = STATES.iter().map(|s| s.2).collect();
    assert_eq!(report["state_changes"], serde_json::json!(states));
    assert_eq!(report["attachments"].as_array().unwrap().len(), 2);
    assert_eq!(report["telemetry_t_s"], serde_json::json!([0.0, 4.999]));

    let (written, bytes) = killed.unwrap();
    let cut = dir.path().join("killed.mcap");
    std::fs::write(&cut, bytes).unwrap();
    let (ok, report) = python_read(&cut, &["--recover"]);
    assert!(ok, "{report:#}");
    let got = report["messages"]["/telemetry"].as_u64().unwrap();
    assert!(
        got <= written && got + 1_000 >= written,
        "{got} recovered of {written}"
    );
    assert_eq!(report["undecodable"], 0);
    assert!(report["stopped"].is_string(), "{report:#}");
    // Read as a complete file, the killed one is a problem.
    let (ok, _) = python_read(&cut, &[]);
    assert!(!ok);
}
