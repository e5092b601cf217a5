//! What the command-line tests share: running the binary, reading metrics.json.

#![allow(dead_code)] // each test file uses a part

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

/// Runs `ehs-sim` with `args`.
pub fn ehs_sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ehs-sim"))
        .args(args)
        .output()
        .expect("ehs-sim runs")
}

/// Runs `ehs-sim` and requires success.
pub fn ok(args: &[&str]) -> Output {
    let out = ehs_sim(args);
    assert!(
        out.status.success(),
        "ehs-sim {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The runs of `DIR/metrics.json`.
pub fn metrics(dir: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(dir.join("metrics.json")).expect("metrics.json");
    let doc: Value = serde_json::from_str(&text).expect("valid JSON");
    doc["runs"].as_array().expect("runs").clone()
}

/// The run of `controller` at `delay`.
pub fn run<'a>(runs: &'a [Value], controller: &str, delay: f64) -> &'a Value {
    runs.iter()
        .find(|r| {
            r["controller"] == controller && (r["delay_s"].as_f64().unwrap() - delay).abs() < 1e-12
        })
        .unwrap_or_else(|| panic!("no run {controller} at {delay}"))
}

/// A number of a run.
pub fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}
