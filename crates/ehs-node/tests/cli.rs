//! The `ehs-node` binary: the memory-bus closed loop (ehsd's control loop around the
//! node) and its candump record checked by cantools, and clear errors for bad input.
//! The cantools checks fail (they do not skip) when python3 or cantools is missing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_ehs-node");
const DBC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/ehs.dbc");
const CHECK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/check_record.py");
const INSTALL: &str = "install Python 3 and cantools (`pip install cantools`)";

fn tmp(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("ehs-node-cli-{name}"))
}

fn plant(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"))
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn python(args: &[&str], stdin: Option<&Path>) -> Output {
    let mut command = Command::new("python3");
    command.args(args);
    if let Some(path) = stdin {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        command.stdin(Stdio::from(file));
    }
    command
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}): {INSTALL}"))
}

/// Runs check_record.py on `log` for the default sine (10 ± 20 deg) with
/// 0.5 deg of margin and Ps = 10 MPa.
fn check_record(log: &Path) -> Output {
    let min = (-10.5f64).to_radians().to_string();
    let max = 30.5f64.to_radians().to_string();
    let log = log.to_str().expect("utf-8 path");
    python(&[CHECK, log, DBC, &min, &max, "10e6"], None)
}

#[test]
fn memory_run_records_a_log_that_cantools_decodes_with_valid_crcs() {
    let log = tmp("memory.log");
    let stats = tmp("memory.json");
    // In real time: the loop keeps ehsd's deadline faults, here with a threshold that a
    // machine busy with other tests does not reach (what is tested is the record).
    let config = tmp("patient.toml");
    std::fs::write(&config, "[realtime]\nmax_consecutive_overruns = 1000\n").expect("write");
    let out = plant(&[
        "--bus",
        "memory",
        "--duration",
        "2",
        "--config",
        config.to_str().expect("utf-8"),
        "--record",
        log.to_str().expect("utf-8"),
        "--stats",
        stats.to_str().expect("utf-8"),
    ]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", text(&out.stderr));
    assert!(
        stdout.contains("tracking error of the true angle"),
        "{stdout}"
    );

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats")).expect("json");
    assert_eq!(json["node"]["sent"]["Sensor"], 2000);
    assert_eq!(json["controller"]["sent"]["ValveCommand"], 2000);
    assert_eq!(json["node"]["deadman_trips"], 0);
    assert_eq!(json["record"]["lost"], 0);
    let rms = json["tracking"]["rms_error_deg"].as_f64().expect("rms");
    assert!(rms < 0.03, "rms {rms} deg");

    // cantools' own decoder, exactly as a user would run it.
    let decoded = python(
        &["-m", "cantools", "decode", "--single-line", DBC],
        Some(&log),
    );
    let decoded_text = text(&decoded.stdout);
    assert!(
        decoded.status.success(),
        "cantools decode failed: {}\n{INSTALL}",
        text(&decoded.stderr)
    );
    let lines: Vec<&str> = decoded_text.lines().collect();
    let recorded = std::fs::read_to_string(&log).expect("log").lines().count();
    assert_eq!(lines.len(), recorded);
    assert!(recorded > 4000, "{recorded} frames");
    for line in &lines {
        let (_, message) = line
            .split_once(" :: ")
            .unwrap_or_else(|| panic!("undecoded: {line}"));
        assert!(
            [
                "ValveCommand(",
                "Sensor(",
                "HeartbeatController(",
                "HeartbeatJoint("
            ]
            .iter()
            .any(|m| message.starts_with(m)),
            "unexpected: {line}"
        );
    }

    let checked = check_record(&log);
    let report = text(&checked.stdout);
    assert!(
        checked.status.success(),
        "{report}\n{}\n{INSTALL}",
        text(&checked.stderr)
    );
    assert!(report.contains(", 0 errors"), "{report}");

    // The check is not vacuous: one flipped data bit fails it.
    let original = std::fs::read_to_string(&log).expect("log");
    let line = original
        .lines()
        .find(|l| l.contains(" 101#"))
        .expect("a sensor frame");
    let hash = line.find('#').expect("#");
    let mut bad_line = line.to_owned();
    let digit = &line[hash + 5..hash + 6];
    let flipped = u8::from_str_radix(digit, 16).expect("hex") ^ 0x1;
    bad_line.replace_range(hash + 5..hash + 6, &format!("{flipped:X}"));
    let corrupted = tmp("corrupted.log");
    std::fs::write(&corrupted, original.replacen(line, &bad_line, 1)).expect("write");
    let checked = check_record(&corrupted);
    assert!(
        !checked.status.success(),
        "a corrupted frame passed:\n{}",
        text(&checked.stdout)
    );
    assert!(text(&checked.stdout).contains("fails its Profile 2 CRC"));
}

#[test]
fn fast_memory_runs_are_deterministic() {
    let run = || {
        let stats = tmp("fast.json");
        let out = plant(&[
            "--bus",
            "memory",
            "--fast",
            "--duration",
            "3",
            "--drop-fraction",
            "0.01",
            "--stats",
            stats.to_str().expect("utf-8"),
        ]);
        assert!(out.status.success(), "{}", text(&out.stderr));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats")).expect("json");
        json
    };
    let (a, b) = (run(), run());
    assert_eq!(a["tracking"], b["tracking"]);
    assert_eq!(
        a["node"]["faults"]["dropped"],
        b["node"]["faults"]["dropped"]
    );
    let dropped = a["node"]["faults"]["dropped"].as_u64().expect("count");
    assert!((10..=60).contains(&dropped), "{dropped} of 3000");
    assert_eq!(a["controller"]["rx"]["Sensor"]["lost_frames"], dropped);
}

#[test]
fn a_memory_run_reports_a_stopped_loop_as_an_error() {
    let out = plant(&[
        "--bus",
        "memory",
        "--fast",
        "--duration",
        "2",
        "--bad-angle",
        "invalid",
        "--bad-angle-after",
        "1",
    ]);
    assert!(!out.status.success());
    let stderr = text(&out.stderr);
    // ehsd's input check, in the period that reads the first bad frame.
    assert!(
        stderr.contains(
            "the closed loop stopped: controller faulted at t = 1.002 s (E102 SensorImplausible"
        ),
        "{stderr}"
    );
}

#[test]
fn valve_fault_flags_reach_the_plant_and_ehsds_loop_trips_on_them() {
    let run = |name: &str, flags: &[&str]| {
        let stats = tmp(&format!("valve-{name}.json"));
        let mut args = vec!["--bus", "memory", "--fast", "--duration", "2", "--stats"];
        args.push(stats.to_str().expect("utf-8"));
        args.extend_from_slice(flags);
        let out = plant(&args);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats")).expect("json");
        (out, json)
    };
    let (out, healthy) = run("healthy", &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(healthy["node"]["faults"]["valve_reversed"], false);
    assert!(healthy["node"]["faults"]["valve_stuck_opening_m"].is_null());
    let rms = healthy["tracking"]["rms_error_deg"].as_f64().expect("rms");
    assert!(rms < 1.0, "{rms}");
    let (reversed_out, reversed) = run("reversed", &["--reversed-valve-after", "1"]);
    let (stuck_out, stuck) = run("stuck", &["--stuck-valve-after", "1"]);
    assert_eq!(reversed["node"]["faults"]["valve_reversed"], true);
    let opening = stuck["node"]["faults"]["valve_stuck_opening_m"].as_f64();
    assert!(opening.is_some_and(f64::is_finite), "{:?}", stuck["node"]);
    // The daemon's loop notices either fault from the joint's motion and stops the run
    // within half a second (the stats are still written).
    for (out, json) in [(reversed_out, reversed), (stuck_out, stuck)] {
        assert_clear_error(
            &out,
            &["the closed loop stopped: controller faulted at t = 1."],
        );
        assert_eq!(json["controller"]["state"], "faulted", "{json}");
        let ending = json["controller"]["ending"].as_str().expect("ending");
        let t_s: f64 = ending
            .split("t = ")
            .nth(1)
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .expect("a trip time");
        assert!((1.0..1.5).contains(&t_s), "{ending}");
    }
}

#[test]
fn a_csv_reference_is_held_to_the_configured_limits() {
    let write = |name: &str, text: &str| {
        let path = tmp(name);
        std::fs::write(&path, text).expect("write");
        path
    };
    let config = |name: &str, csv: &Path, extra: &str| {
        let text = format!(
            "[reference]\ntrajectory = \"{}\"\n{extra}",
            csv.to_str().expect("utf-8")
        );
        write(&format!("{name}.toml"), &text)
    };
    let run = |config: &Path| {
        plant(&[
            "--bus",
            "memory",
            "--fast",
            "--duration",
            "0.2",
            "--config",
            config.to_str().expect("utf-8"),
        ])
    };
    // 50 deg: inside +-120 deg, beyond the default soft limit of 45 deg.
    let high = write("high.csv", "time_s,angle_rad\n0,0\n2,0.8727\n");
    assert_clear_error(&run(&config("high", &high, "")), &["angle_max_rad"]);
    let ok = write("ok.csv", "time_s,angle_rad\n0,0\n2,0.5\n");
    assert!(run(&config("ok", &ok, "")).status.success());
    let narrow = config("narrow", &ok, "[limits]\nangle_soft_max_deg = 20.0\n");
    assert_eq!(run(&narrow).status.code(), Some(1));
}

/// One error line on stderr, no panic, exit status 1.
fn assert_clear_error(out: &Output, needles: &[&str]) {
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("ehs-node: error: "), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "{needle:?} missing from {stderr}");
    }
}

#[test]
fn interface_errors_name_the_interface_and_the_cause() {
    for iface in ["vcan0", "nosuchcan7"] {
        let out = plant(&["--iface", iface, "--duration", "0.1"]);
        let stderr = text(&out.stderr);
        // The cause depends on the kernel: this project's machines have no
        // CAN at all; elsewhere the interface is missing or down.
        let cause = [
            "this kernel has no CAN support",
            "no such CAN interface",
            "is down",
        ]
        .into_iter()
        .find(|c| stderr.contains(c));
        if iface == "vcan0" && out.status.success() {
            continue; // a host with vcan0 up
        }
        assert!(cause.is_some(), "no cause in {stderr}");
        assert_clear_error(&out, &[iface]);
    }
    let out = plant(&["--iface", "bad/name"]);
    assert_clear_error(&out, &["invalid CAN interface name \"bad/name\""]);
}

#[test]
fn usage_and_config_errors_are_one_clear_line() {
    assert_clear_error(&plant(&[]), &["give --iface IFACE"]);
    assert_clear_error(
        &plant(&["--bus", "memory"]),
        &["--bus memory needs --duration"],
    );
    assert_clear_error(
        &plant(&["--bus", "memory", "--iface", "vcan0", "--duration", "1"]),
        &["exclude each other"],
    );
    assert_clear_error(
        &plant(&["--bus", "memory", "--duration", "1", "--deadman-ms", "40"]),
        &["bus.timing.valve_deadman_us", "--deadman-ms"],
    );
    assert_clear_error(
        &plant(&["--bus", "memory", "--duration", "1", "--jitter-us", "1000"]),
        &["--jitter-us: must be at most the sensor period less one node step"],
    );
    let config = tmp("bad.toml");
    std::fs::write(&config, "[plant]\nJ = 1.0\nbeta_e = -7e8\n").expect("write");
    let out = plant(&[
        "--bus",
        "memory",
        "--duration",
        "1",
        "--config",
        config.to_str().expect("utf-8"),
    ]);
    assert_clear_error(&out, &["bad.toml:3:", "[plant] beta_e"]);
    let missing = plant(&[
        "--bus",
        "memory",
        "--duration",
        "1",
        "--config",
        "/nonexistent/ehsd.toml",
    ]);
    assert_clear_error(&missing, &["/nonexistent/ehsd.toml: cannot read"]);
}

#[test]
fn node_id_errors_are_one_clear_line() {
    let iface = ["--iface", "vcan0", "--duration", "0.1"];
    let with = |more: &[&str]| plant(&[&iface[..], more].concat());
    for bad in ["0", "5"] {
        assert_clear_error(
            &with(&["--node-id", "1", "--node-id", bad]),
            &[&format!("--node-id {bad}: a node id is 1..=4")],
        );
    }
    assert_clear_error(
        &with(&["--node-id", "2", "--node-id", "1", "--node-id", "2"]),
        &["--node-id 2 is given twice"],
    );
    assert_clear_error(
        &with(&["--node-id", "1", "--node-id", "2", "--fault-node", "3"]),
        &["--fault-node 3 is not a node id served (--node-id: 1, 2)"],
    );
    // Without --node-id the node id is 1.
    assert_clear_error(
        &with(&["--fault-node", "2", "--stuck-valve-after", "1"]),
        &["--fault-node 2 is not a node id served (--node-id: 1)"],
    );
    assert_clear_error(
        &plant(&["--bus", "memory", "--duration", "1", "--node-id", "1"]),
        &["--node-id is for --iface: --bus memory runs one joint"],
    );
    // The fault flags are checked on the node they are injected into.
    assert_clear_error(
        &with(&["--node-id", "2", "--fault-node", "2", "--jitter-us", "1000"]),
        &["--jitter-us: must be at most the sensor period less one node step"],
    );
}

#[test]
fn several_node_ids_of_a_joints_config_get_as_far_as_the_interface() {
    // Two joints, the second with its own plant: both nodes are built (their settings
    // checked) before the interface is opened, which names itself in its error.
    let config = tmp("two-joints.toml");
    std::fs::write(
        &config,
        "[[joint]]\nname = \"left\"\nnode_id = 1\n\n[[joint]]\nname = \"right\"\nnode_id = 2\n\n\
         [joint.plant]\nJ = 0.2\n",
    )
    .expect("write");
    let config = config.to_str().expect("utf-8");
    let out = plant(&[
        "--iface",
        "nosuchcan7",
        "--config",
        config,
        "--node-id",
        "1",
        "--node-id",
        "2",
        "--fault-node",
        "1",
        "--stuck-valve-after",
        "1",
    ]);
    assert_clear_error(&out, &["nosuchcan7"]);
}
