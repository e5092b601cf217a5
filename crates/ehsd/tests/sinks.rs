//! A telemetry sink that fails never ends control: the `ehsd` binary on `config/sim.toml`
//! with its CSV on a full disk (`/dev/full`) or on a pipe whose reader goes away runs to
//! the end of `--duration`, ramps the valve to zero, reports the sink in the summary's
//! `telemetry_error` and exits with the lost-sink status. A second instance on the same
//! socket, or on another one but with the same CSV, is refused before it touches the
//! first one's files.

mod rig;

use std::io::Read as _;
use std::time::{Duration, Instant};

use rig::process::{Daemon, WAIT, ehsd, shipped_sim, timed};

/// `ehsd::supervisor::exit::SINK_LOST` and `REFUSED`.
const SINK_LOST: i32 = 4;
const REFUSED: i32 = 78;
/// `--duration` of the runs, s, and `config/sim.toml`'s control period (the default).
const RUN_S: f64 = 3.0;
const PERIOD_S: f64 = 1e-3;

/// The run completed despite the lost sink: its cycles, a clean stop, the error named.
fn completed_without_the_sink(code: Option<i32>, s: &serde_json::Value, log: &str, error: &str) {
    assert_eq!(code, Some(SINK_LOST), "{s}\n{log}");
    // To the end of --duration on the loop's own schedule: the periods it ran plus the
    // deadlines it skipped (a busy machine makes it skip some, a lost sink must not end
    // it early).
    let scheduled = s["cycles"].as_u64().unwrap_or(0) + s["missed_deadlines"].as_u64().unwrap_or(0);
    assert!(scheduled as f64 >= RUN_S / PERIOD_S, "{s}");
    // Stopped by the ramp to zero at the end of the run, nothing latched.
    assert_eq!(s["final_state"], "disabled", "{s}");
    assert_eq!(s["faults"], serde_json::json!([]), "{s}");
    assert!(s["rmse_deg"].as_f64().is_some(), "{s}");
    let e = s["telemetry_error"].as_str().unwrap_or_default();
    assert!(e.contains("telemetry CSV") && e.contains(error), "{s}");
    assert_eq!(s["sink_failures"].as_array().map(Vec::len), Some(1), "{s}");
    assert_eq!(log.matches("telemetry CSV failed").count(), 1, "{log}");
}

#[test]
fn a_full_disk_under_the_csv_does_not_end_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = shipped_sim(dir.path(), "/dev/full", "");
    let (code, s, log) = timed(&cfg, RUN_S);
    completed_without_the_sink(code, &s, &log, "No space left on device");
}

#[test]
fn a_pipe_whose_reader_goes_away_does_not_end_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("telemetry.fifo");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    // The reader takes the header and a few rows, then closes its end.
    let reader_path = fifo.clone();
    let reader = std::thread::spawn(move || {
        let mut f = std::fs::File::open(reader_path).unwrap();
        let mut buf = vec![0u8; 64 << 10];
        f.read_exact(&mut buf).unwrap();
    });
    let cfg = shipped_sim(dir.path(), &fifo.display().to_string(), "");
    let (code, s, log) = timed(&cfg, RUN_S);
    reader.join().unwrap();
    completed_without_the_sink(code, &s, &log, "Broken pipe");
}

#[test]
fn a_second_instance_is_refused_before_it_touches_the_first_ones_files() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("telemetry.csv");
    let cfg = shipped_sim(dir.path(), &csv.display().to_string(), "");
    let first = Daemon::start(&cfg, dir.path().join("ehsd.sock"));
    first.wait_state("disabled");
    let deadline = Instant::now() + WAIT;
    while std::fs::metadata(&csv).map_or(0, |m| m.len()) < 100_000 {
        assert!(
            Instant::now() < deadline,
            "the first instance writes no CSV"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let before = std::fs::metadata(&csv).unwrap().len();
    let out = ehsd(&cfg, &[]).output().unwrap();
    assert_eq!(out.status.code(), Some(REFUSED), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("another ehsd runs"), "{err}");
    // Not truncated, still written, the first instance still answers.
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("cycle,t_s,state,"), "the header is gone");
    assert!(text.len() as u64 >= before);
    assert_eq!(first.status().state, "disabled");
    // On another socket, but writing the same CSV: refused as well.
    let other = dir.path().join("other.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&other, text.replace("ehsd.sock", "other.sock")).unwrap();
    let out = ehsd(&other, &[]).output().unwrap();
    assert_eq!(out.status.code(), Some(REFUSED), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("another ehsd writes") && err.contains("csv_path"),
        "{err}"
    );
    assert!(first.terminate().success());
}
