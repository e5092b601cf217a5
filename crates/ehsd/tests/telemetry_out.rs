//! The telemetry that leaves the daemon besides the CSV: the MCAP recording (read back
//! with the `mcap` crate and with the reference Python reader), the live UDP stream
//! (received on the loopback: fields and decimation on the daemon's clock; nobody
//! listening is counted, never an error) and the disk cap (the oldest of its own recordings go,
//! never this run's). The `ehsd` binary on `config/sim.toml`.

mod rig;

use std::net::UdpSocket;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, SystemTime};

use ehs_socket::Request;
use ehs_telemetry::{Event, EventKind, LatencyStats, Telemetry};
use rig::process::{Daemon, shipped_sim, timed};
use serde_json::Value;

/// `config/sim.toml` with the CSV in `dir` and `keys` added to `[telemetry]`.
fn config(dir: &Path, keys: &str) -> std::path::PathBuf {
    let csv = dir.join("telemetry.csv").display().to_string();
    let path = shipped_sim(dir, &csv, "");
    let text = std::fs::read_to_string(&path).unwrap();
    let line = format!("csv_path = \"{csv}\"");
    std::fs::write(&path, text.replace(&line, &format!("{line}\n{keys}"))).unwrap();
    path
}

/// Every message of an MCAP file by topic, decoded.
fn messages(bytes: &[u8]) -> Vec<(String, u64, Value)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v = serde_json::from_slice(&m.data).unwrap();
            (m.channel.topic.clone(), m.log_time, v)
        })
        .collect()
}

#[test]
fn a_run_is_recorded_as_mcap_with_its_events_its_configuration_and_its_latency() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("run.mcap");
    let cfg = config(dir.path(), &format!("mcap_path = \"{}\"", file.display()));
    let d = Daemon::start(&cfg, dir.path().join("ehsd.sock"));
    d.wait_state("disabled");
    d.ok(Request::Arm);
    d.wait_state("armed");
    d.ok(Request::Start { trajectory: None });
    d.wait_state("running");
    // A reload with a changed file: attached again.
    let reloaded = std::fs::read_to_string(&cfg).unwrap() + "\n# reloaded\n";
    std::fs::write(&cfg, &reloaded).unwrap();
    d.ok(Request::Reload);
    d.ok(Request::Stop);
    d.wait_state("disabled");
    assert!(!d.request(Request::Start { trajectory: None }).is_ok());
    assert!(d.terminate().success());

    let bytes = std::fs::read(&file).unwrap();
    let all = messages(&bytes);
    let telemetry: Vec<Telemetry> = all
        .iter()
        .filter(|(t, _, _)| t == "/telemetry")
        .map(|(_, log_time, v)| {
            let t: Telemetry = serde_json::from_value(v.clone()).unwrap();
            assert_eq!(
                *log_time,
                ehs_mcap::log_time_ns(t.t_s),
                "log time: the daemon's clock"
            );
            t
        })
        .collect();
    assert!(telemetry.len() > 100, "{}", telemetry.len());
    assert!(
        telemetry.windows(2).all(|w| w[1].cycle == w[0].cycle + 1),
        "every period"
    );
    assert!(
        telemetry
            .iter()
            .any(|t| t.state_code == Some(3) && t.current_a.is_some())
    );
    assert_events(&all);
    let latency: Vec<LatencyStats> = all
        .iter()
        .filter(|(t, _, _)| t == "/latency")
        .map(|(_, _, v)| serde_json::from_value(v.clone()).unwrap())
        .collect();
    assert_eq!(latency.len(), 1);
    assert!(latency[0].cycles >= telemetry.len() as u64 && latency[0].wakeup_latency_us.p99 > 0.0);

    assert_attached(&bytes, &reloaded);

    assert_the_reference_reader_reads(&file);
}

/// The state changes and the operator's commands, in order, as events.
fn assert_events(all: &[(String, u64, Value)]) {
    let events: Vec<Event> = all
        .iter()
        .filter(|(t, _, _)| t == "/events")
        .map(|(_, _, v)| serde_json::from_value(v.clone()).unwrap())
        .collect();
    let states: Vec<&str> = events
        .iter()
        .filter(|e| e.kind == EventKind::State)
        .map(|e| e.state.name())
        .collect();
    assert_eq!(
        states,
        [
            "disabled", "arming", "armed", "running", "stopping", "disabled"
        ]
    );
    let texts: Vec<&str> = events.iter().map(|e| e.text.as_str()).collect();
    for line in ["arm: accepted", "start: accepted", "stop: accepted"] {
        assert!(texts.contains(&line), "{line} not in {texts:?}");
    }
    assert!(
        texts.iter().any(|t| t.starts_with("start: refused")),
        "{texts:?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("configuration reloaded")),
        "{texts:?}"
    );
}

/// The config as attached (as read, and after the reload) and the run's metadata.
fn assert_attached(bytes: &[u8], reloaded: &str) {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let attached: Vec<Vec<u8>> = summary
        .attachment_indexes
        .iter()
        .map(|i| mcap::read::attachment(bytes, i).unwrap().data.into_owned())
        .collect();
    assert_eq!(attached.len(), 2, "as read and after the reload");
    assert_eq!(attached[1], reloaded.as_bytes());
    let run = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(bytes, i).unwrap())
        .find(|m| m.name == "run")
        .unwrap();
    assert_eq!(run.metadata["tool"], "ehsd");
    assert_eq!(run.metadata["backend"], "sim");
    assert_eq!(
        run.metadata["schema_version"],
        ehs_telemetry::SCHEMA_VERSION.to_string()
    );
    assert_eq!(
        run.metadata["config_sha256"],
        ehs_mcap::sha256_hex(&attached[0])
    );
}

/// The reference Python reader (the mcap package) reads the file independently.
fn assert_the_reference_reader_reads(file: &std::path::Path) {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../ehs-mcap/tests/read_mcap.py"
    );
    let py = Command::new("python3")
        .arg(script)
        .arg(file)
        .args(["--min-telemetry", "100", "--require-config"])
        .output()
        .expect("python3 with the mcap package (`python3 -m pip install mcap`)");
    assert!(
        py.status.success(),
        "{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
}

#[test]
fn the_live_stream_reaches_a_listener_once_per_slot_of_the_daemons_clock() {
    let dir = tempfile::tempdir().unwrap();
    let listener = UdpSocket::bind("127.0.0.1:0").unwrap();
    let target = listener.local_addr().unwrap();
    let cfg = config(
        dir.path(),
        &format!("stream_udp = \"{target}\"\nstream_hz = 100"),
    );
    // Read while the daemon sends; the timeout only ends the reading after the run.
    listener
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let reader = std::thread::spawn(move || {
        let mut got = Vec::new();
        let mut buf = [0u8; 65_536];
        while let Ok(n) = listener.recv(&mut buf) {
            got.push(serde_json::from_slice::<Value>(&buf[..n]).unwrap());
        }
        got
    });
    let (code, s, log) = timed(&cfg, 2.0);
    assert_eq!(code, Some(0), "{s}\n{log}");
    let got = reader.join().unwrap();
    let report = &s["sinks"]["UDP stream"];
    assert_eq!(report["send_errors"], 0, "{s}");
    assert_eq!(report["sent"].as_u64(), Some(got.len() as u64), "{s}");
    // One per 10 ms slot of the run's own clock (one period of 1 ms per cycle), however
    // many cycles the machine managed in the wall time of the run.
    let cycles = s["cycles"].as_u64().unwrap();
    assert_eq!(s["telemetry_dropped"], 0, "{s}");
    assert!(
        (got.len() as u64).abs_diff(cycles / 10) <= 2,
        "{} datagrams in {cycles} cycles",
        got.len()
    );
    let mut slots = Vec::new();
    for d in &got {
        let o = d.as_object().unwrap();
        assert!(o.values().all(Value::is_number), "{d}");
        for key in ["state_code", "ref_rad", "latency_s", "dead_time_est_s"] {
            assert!(o.contains_key(key), "{key} missing: {d}");
        }
        if o["state_code"] == 3 {
            for key in ["theta_meas_rad", "current_a"] {
                assert!(o.contains_key(key), "{key} missing while running: {d}");
            }
        }
        let t = o["timestamp"].as_f64().unwrap();
        assert_eq!(o["t_s"], o["timestamp"]);
        slots.push((t * 100.0 + 1e-6).floor() as u64);
    }
    // One datagram per 10 ms of the daemon's clock, none skipped, none twice.
    assert!(slots.windows(2).all(|w| w[1] == w[0] + 1), "{slots:?}");
    assert!(log.contains("unauthenticated"), "{log}");
}

#[test]
fn nobody_listening_and_the_disk_cap_never_end_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    // Three older recordings of 3 MB of this daemon's (on its list, as its earlier runs
    // left them); the cap is 5 MB: the two oldest go, and this run's files (its CSV and
    // its recording) have 2 MB, more than the longest wait for the arming can fill (the
    // cycles before the trajectory starts depend on the machine's speed). Older still, a
    // user's files: one named like a recording.
    let recordings = dir.path().join("rec");
    std::fs::create_dir_all(&recordings).unwrap();
    let aged = |path: &Path, age_s: u64| {
        std::fs::write(path, vec![0u8; 3_000_000]).unwrap();
        std::fs::File::options()
            .write(true)
            .open(path)
            .unwrap()
            .set_modified(SystemTime::now() - Duration::from_secs(age_s))
            .unwrap();
    };
    let owner = ehs_retention::Owner::new(&dir.path().join("ehsd.sock"));
    let list = ehs_retention::Manifest::new(&dir.path().join("blackbox"), owner);
    let old: Vec<_> = [
        "ehsd-20260101T000000Z.mcap",
        "ehsd-20260102T000000Z.mcap",
        "ehsd-20260103T000000Z.mcap",
    ]
    .iter()
    .enumerate()
    .map(|(i, name)| {
        let p = recordings.join(name);
        aged(&p, 3_000 - 1_000 * i as u64);
        list.claim(&p, "earlier", ehs_retention::Claim::Writing)
            .unwrap();
        list.finish(&p).unwrap();
        p
    })
    .collect();
    let unrelated = recordings.join("notes.mcap");
    aged(&unrelated, 10_000);
    let lookalike = recordings.join("ehsd-20251231T000000Z.mcap");
    aged(&lookalike, 10_000);
    let template = recordings.join("ehsd-{start}.mcap");
    let cfg = config(
        dir.path(),
        &format!(
            "mcap_path = \"{}\"\nstream_udp = \"127.0.0.1:{port}\"\ndisk_cap_mb = 5",
            template.display()
        ),
    );
    let (code, s, log) = timed(&cfg, 1.0);
    assert_eq!(code, Some(0), "{s}\n{log}");
    assert_eq!(s["telemetry_error"], Value::Null, "{s}");
    assert!(
        s["sinks"]["UDP stream"]["send_errors"].as_u64().unwrap() > 0,
        "{s}"
    );
    assert_eq!(log.matches("live stream: send failed").count(), 1, "{log}");
    // 9 MB of old recordings: the two oldest go at start-up; this run's stays.
    assert!(
        !old[0].exists() && !old[1].exists() && old[2].exists(),
        "{log}"
    );
    assert!(unrelated.exists() && lookalike.exists());
    assert_eq!(s["sinks"]["disk cap"]["removed_files"], 2, "{s}");
    let this_run: Vec<_> = std::fs::read_dir(&recordings)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| {
            n.starts_with("ehsd-") && !n.starts_with("ehsd-2026010") && !n.starts_with("ehsd-2025")
        })
        .collect();
    assert_eq!(this_run.len(), 1, "{this_run:?}");
    assert_eq!(
        s["sinks"]["MCAP recording"]["path"],
        recordings.join(&this_run[0]).display().to_string()
    );
}

#[test]
fn a_running_csv_over_the_disk_cap_is_a_lost_sink_and_control_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    // 1000 bytes: less than the CSV's first rows.
    let cfg = config(dir.path(), "disk_cap_mb = 0.001");
    let (code, s, log) = timed(&cfg, 1.0);
    assert_eq!(code, Some(4), "{s}\n{log}");
    let e = s["telemetry_error"].as_str().unwrap_or_default();
    assert!(
        e.starts_with("telemetry CSV at ") && e.contains("[telemetry] disk_cap_mb = 0.001"),
        "{s}"
    );
    assert_eq!(s["final_state"], "disabled", "{s}");
    // Control went on to the end of the second: the periods the loop ran plus the
    // deadlines it skipped (1 ms each).
    let scheduled = s["cycles"].as_u64().unwrap() + s["missed_deadlines"].as_u64().unwrap();
    assert!(scheduled >= 1000, "{s}");
    let csv = std::fs::metadata(dir.path().join("telemetry.csv")).unwrap();
    assert!(csv.len() <= 1_000, "{} bytes", csv.len());
}
