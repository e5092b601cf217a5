//! `ehs-sim identify` as a user runs it: a log of a mismatched rig from `ehs-sim compare`,
//! the identified config, ehsd's telemetry format, and bad logs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ehs_sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ehs-sim"))
        .args(args)
        .output()
        .expect("ehs-sim runs")
}

fn ok(args: &[&str]) -> Output {
    let out = ehs_sim(args);
    assert!(
        out.status.success(),
        "ehs-sim {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The nominal rig config: the controller assumes 0.1 s; CAN resolution on the sensors;
/// a non-default section that must survive identification.
const BASE: &str = "[plant]\ndead_time_s = 0.1\nangle_resolution_rad = 1e-4\n\
                    pressure_resolution_pa = 1000.0\n\n[reference]\nsine_frequency_hz = 0.5 # mine\n";
/// The rig: 10-25 % off, the dead time 7 ms longer.
const MISMATCH: &str = "Kv=0.8,Ps=1.15,J=1.2,B=0.85,Ci=1.25,gravity_torque=0.8,dead_time_s=1.07";

/// Writes the base config and records a 12 s excitation run of the mismatched rig.
fn excitation_log(dir: &Path) -> (PathBuf, PathBuf) {
    let base = dir.join("base.toml");
    std::fs::write(&base, BASE).unwrap();
    let out = dir.join("exc");
    ok(&[
        "compare",
        "--trajectory",
        "excitation",
        "--controllers",
        "smc-sp",
        "--delays",
        "0.1",
        "--duration",
        "12",
        "--mismatch",
        MISMATCH,
        "--plant",
        base.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (base, out.join("smc-sp_excitation_d0.100.csv"))
}

fn identify(log: &Path, base: &Path, out: &Path) -> Output {
    ehs_sim(&[
        "identify",
        "--input",
        log.to_str().unwrap(),
        "--config",
        base.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--dead-time-max-s",
        "0.13",
    ])
}

/// (value, half-width) of the report line of group `name`.
fn estimate(report: &str, name: &str) -> (f64, f64) {
    let line = report
        .lines()
        .find(|l| l.trim_start().starts_with(name) && l.contains("+-"))
        .unwrap_or_else(|| panic!("no {name} in {report}"));
    let rest = line.trim_start()[name.len()..].trim_start();
    let mut words = rest.split_whitespace();
    let value: f64 = words.next().unwrap().parse().unwrap();
    assert_eq!(words.next(), Some("+-"), "{line}");
    let hw: f64 = words.next().unwrap().parse().unwrap();
    (value, hw)
}

#[test]
fn a_mismatched_rig_is_identified_within_its_intervals_and_written_into_the_named_keys() {
    let dir = tempfile::tempdir().unwrap();
    let (base, log) = excitation_log(dir.path());
    let out = dir.path().join("identified.toml");
    let run = identify(&log, &base, &out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report = String::from_utf8_lossy(&run.stdout);
    // Piped stderr: a line per phase, the scans' progress by quarters, no ANSI codes.
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!err.contains('\x1b'), "{err}");
    for phase in [
        "identify: reading",
        "identify: mechanics: fitting",
        "identify: dead time: scan 1 of 2: the load-pressure residual at each of 131",
        "identify: dead time: refining from",
        "identify: dead time: scan 2 of 2",
        "identify: load pressure: fitting",
        "identify: replay:",
        "identify:   candidates: 131/131 (100 %)",
    ] {
        assert!(err.contains(phase), "no '{phase}' in {err}");
    }
    let nominal = ehs_model::PlantParams::default();
    let a1r = nominal.derived().a1r;
    let truth = ehs_model::PlantParams {
        J: 1.2,
        B: 0.85 * nominal.B,
        gravity_torque: 0.8 * nominal.gravity_torque,
        Kv: 0.8 * nominal.Kv,
        Ps: 1.15 * nominal.Ps,
        Ci: 1.25 * nominal.Ci,
        ..nominal.clone()
    };
    let d = truth.derived();
    let groups = [
        ("A1R/J", a1r / truth.J),
        ("B/J", truth.B / truth.J),
        ("g/J", truth.gravity_torque / truth.J),
        ("kh", d.kh),
        ("Ctp", d.ctp),
        ("G", d.flow_gain),
        ("Ps", truth.Ps),
        ("dead time", 0.107),
    ];
    for (name, want) in groups {
        let (value, hw) = estimate(&report, name);
        assert!(
            (value - want).abs() <= hw,
            "{name}: {value} +- {hw}, truth {want}\n{report}"
        );
    }
    let (tau, _) = estimate(&report, "dead time");
    assert!((tau - 0.107).abs() < 1e-3, "{tau}");

    let config = ehs_config::Config::load(&out).expect("the written config loads");
    let p = &config.plant;
    assert_eq!(p.dead_time_s, 0.107);
    for (got, want) in [
        (p.J, truth.J),
        (p.B, truth.B),
        (p.gravity_torque, truth.gravity_torque),
        (p.Kv, truth.Kv),
        (p.Ps, truth.Ps),
        (p.Ci, truth.Ci),
        (p.beta_e, truth.beta_e),
    ] {
        assert!((got / want - 1.0).abs() < 0.01, "{got} vs {want}");
    }
    // Geometry, the other factors of each group, and every other section as they were.
    assert_eq!(
        (p.R, p.piston_diameter, p.rod_diameter),
        (nominal.R, nominal.piston_diameter, nominal.rod_diameter)
    );
    assert_eq!(
        (p.Ce, p.Vt, p.Cd, p.w, p.rho),
        (nominal.Ce, nominal.Vt, nominal.Cd, nominal.w, nominal.rho)
    );
    assert_eq!(p.angle_resolution_rad, 1e-4);
    assert_eq!(config.reference.sine_frequency_hz, 0.5);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("# mine") && text.contains("identified by ehs-sim identify on"),
        "{text}"
    );
    assert!(text.contains(log.to_str().unwrap()), "names the log");
}

/// Rewrites an ehs-sim log as ehsd telemetry (the rows of
/// `crates/ehsd/src/supervisor/sinks/row.rs`), with rows before arming and a lost frame
/// that must be skipped.
fn as_telemetry(sim: &Path, out: &Path) {
    let mut r = csv::Reader::from_path(sim).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (t, th, u, pl) = (
        col("t_s"),
        col("theta_meas_rad"),
        col("current_a"),
        col("pl_pa"),
    );
    let mut w = csv::Writer::from_path(out).unwrap();
    w.write_record(
        "cycle,t_s,state,fault_code,theta_meas_rad,theta_true_rad,theta_used_rad,ref_rad,current_a,pl_pa,\
         divergence_rad,sensor_age_s,latency_s,exec_s,overruns,rejected_frames"
            .split(','),
    )
    .unwrap();
    for k in 0..50 {
        let t = format!("{}", -0.05 + f64::from(k) * 1e-3);
        w.write_record([
            &k.to_string(),
            &t,
            "armed",
            "0",
            "NaN",
            "NaN",
            "0",
            "0",
            "0",
            "NaN",
            "0",
            "0",
            "0",
            "0",
            "0",
            "0",
        ])
        .unwrap();
    }
    for (k, rec) in r.records().enumerate() {
        let rec = rec.unwrap();
        let theta = if k == 9000 { "NaN" } else { &rec[th] };
        let cycle = (k + 50).to_string();
        w.write_record([
            &cycle, &rec[t], "running", "0", theta, "NaN", "0", "0", &rec[u], &rec[pl], "0", "0",
            "0", "0", "0", "0",
        ])
        .unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn ehsd_telemetry_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let (base, log) = excitation_log(dir.path());
    let tele = dir.path().join("telemetry.csv");
    as_telemetry(&log, &tele);
    let out = dir.path().join("identified.toml");
    let run = identify(&tele, &base, &out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report = String::from_utf8_lossy(&run.stdout);
    assert!(
        report.contains("ehsd telemetry CSV") && report.contains("in 2 segments"),
        "{report}"
    );
    let (tau, _) = estimate(&report, "dead time");
    assert!((tau - 0.107).abs() < 1e-3, "{tau}");
    assert_eq!(
        ehs_config::Config::load(&out).unwrap().plant.dead_time_s,
        0.107
    );
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn refused(log: &Path, out: &Path) -> String {
    let run = ehs_sim(&[
        "identify",
        "--input",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert!(!out.exists(), "nothing is written for a refused log");
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    let last = err.lines().last().unwrap_or_default().to_owned();
    assert!(last.starts_with("ehs-sim: error: "), "{err}");
    last
}

#[test]
fn bad_logs_are_refused_with_the_file_line_and_reason() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.toml");
    let head = "t_s,current_a,theta_meas_rad,pl_pa\n";
    let rows = |n: usize| {
        (0..n)
            .map(|k| format!("{},0.001,{},2e5\n", k as f64 * 1e-3, 0.1 + 1e-3 * k as f64))
            .collect::<String>()
    };
    let missing = write(
        dir.path(),
        "missing.csv",
        "t_s,current_a,theta_meas_rad\n0,0,0\n",
    );
    assert!(refused(&missing, &out).contains("missing.csv:1: missing column 'pl_pa'"));
    let short = write(dir.path(), "short.csv", &(head.to_owned() + &rows(300)));
    assert!(refused(&short, &out).contains("short.csv: too few samples"));
    let back = write(
        dir.path(),
        "back.csv",
        &format!("{head}0,0,0,0\n0.001,0,0,0\n0.0005,0,0,0\n"),
    );
    assert!(refused(&back, &out).contains("back.csv:4: t_s not increasing"));
    let nan = write(
        dir.path(),
        "nan.csv",
        &format!("{head}0,0,0,0\n0.001,0,NaN,0\n"),
    );
    assert!(refused(&nan, &out).contains("nan.csv:3: theta_meas_rad must be finite"));
}

#[test]
fn a_hold_warns_that_nothing_is_excited_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.toml");
    // 5 s at rest holding gravity, with quantisation-sized noise on the angle.
    let mut text = String::from("t_s,current_a,theta_meas_rad,pl_pa\n");
    for k in 0..5000 {
        let noise = if k % 7 < 3 { 1e-4 } else { 0.0 };
        text += &format!(
            "{},1e-5,{},{}\n",
            k as f64 * 1e-3,
            0.2 + noise,
            396_000.0 + 1000.0 * f64::from(k % 3 == 0)
        );
    }
    let hold = write(dir.path(), "hold.csv", &text);
    let run = ehs_sim(&[
        "identify",
        "--input",
        hold.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--dead-time-max-s",
        "0.13",
    ]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && !out.exists(), "{err}");
    assert!(err.contains("warning: nothing is excited"), "{err}");
    assert!(
        err.contains("warning: the log does not determine A1R/J"),
        "{err}"
    );
    assert!(
        err.contains("nothing is excited enough to identify; no config written"),
        "{err}"
    );
}
