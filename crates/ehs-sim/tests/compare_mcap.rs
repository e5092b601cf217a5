//! `ehs-sim compare --mcap`: every run in one MCAP file with ehsd's telemetry schema, read
//! back with the `mcap` crate and with the reference Python reader.

use std::collections::BTreeMap;
use std::process::Command;

use ehs_telemetry::Telemetry;

mod common;

#[test]
fn compare_writes_every_run_to_one_mcap_file_with_the_daemons_schema() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let file = dir.path().join("compare.mcap");
    common::ok(&[
        "compare",
        "--trajectory",
        "sine",
        "--delays",
        "0.1",
        "--controllers",
        "smc-sp,smc",
        "--duration",
        "2",
        "--config",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sim.toml"),
        "--out",
        out,
        "--mcap",
        file.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&file).unwrap();
    let mut runs: BTreeMap<String, Vec<Telemetry>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(
            serde_json::from_slice::<serde_json::Value>(&schema.data).unwrap(),
            ehs_mcap::json_schema::<Telemetry>(),
            "ehsd's schema"
        );
        let t: Telemetry = serde_json::from_slice(&m.data).unwrap();
        assert_eq!(m.log_time, ehs_mcap::log_time_ns(t.t_s));
        runs.entry(m.channel.topic.clone()).or_default().push(t);
    }
    let topics: Vec<&str> = runs.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        [
            "/smc-sp_sine_d0.100/telemetry",
            "/smc_sine_d0.100/telemetry"
        ]
    );
    // Every period of the run's CSV, the same values.
    let csv = std::fs::read_to_string(dir.path().join("smc-sp_sine_d0.100.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    let sp = &runs["/smc-sp_sine_d0.100/telemetry"];
    assert_eq!(sp.len(), rows.len());
    for (i, (t, row)) in sp.iter().zip(&rows).enumerate() {
        assert_eq!(t.cycle, i as u64);
        let cols: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!(t.t_s, cols[0]);
        assert_eq!(t.ref_rad, Some(cols[1]));
        assert_eq!(t.theta_true_rad, Some(cols[2]));
        assert_eq!(t.current_a, Some(cols[6]));
        assert!(
            t.state_code.is_none() && t.latency_s.is_none(),
            "offline: none"
        );
    }
    // The robust SMC-SP estimates, SMC does not.
    assert!(sp.last().unwrap().dead_time_est_s.is_some());
    assert!(
        runs["/smc_sine_d0.100/telemetry"][10]
            .dead_time_est_s
            .is_none()
    );

    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let metadata: Vec<_> = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&bytes, i).unwrap())
        .collect();
    let names: Vec<&str> = metadata.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["run", "config", "metrics", "metrics"]);
    assert!(metadata[0].metadata["command"].contains("--mcap"));
    assert_eq!(metadata[2].metadata["controller"], "smc-sp");
    assert!(metadata[2].metadata["rmse_deg"].parse::<f64>().unwrap() < 0.1);
    assert_eq!(summary.attachment_indexes.len(), 1);

    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../ehs-mcap/tests/read_mcap.py"
    );
    let py = Command::new("python3")
        .arg(script)
        .arg(&file)
        .args(["--min-telemetry", "4000", "--require-config"])
        .output()
        .expect("python3 with the mcap package is needed (`python3 -m pip install mcap`)");
    assert!(
        py.status.success(),
        "{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
}
