//! The `ehs-sim` command line as a user runs it: the paper's findings, the replay against
//! an independent integration, and clear errors for bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

use common::{ehs_sim, metrics, num, ok, run};

#[test]
fn sine_smc_sp_compensates_the_dead_time_and_smc_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    ok(&[
        "compare",
        "--trajectory",
        "sine",
        "--delays",
        "0,0.05,0.1",
        "--controllers",
        "smc,smc-sp",
        "--out",
        out,
    ]);
    let runs = metrics(dir.path());
    assert_eq!(runs.len(), 6);
    let smc0 = num(run(&runs, "smc", 0.0), "rmse_deg");
    for delay in [0.05, 0.1] {
        let sp = run(&runs, "smc-sp", delay);
        let smc = run(&runs, "smc", delay);
        assert_eq!(sp["stable"], true);
        let sp_rmse = num(sp, "rmse_deg");
        assert!(
            sp_rmse <= 1.5 * smc0 + 0.05,
            "smc-sp {delay}: {sp_rmse} vs smc at 0 s {smc0}"
        );
        assert!(
            smc["stable"] == false || num(smc, "rmse_deg") >= 10.0 * sp_rmse,
            "smc at {delay} s should be >= 10x worse: {smc}"
        );
        assert!(sp["overshoot_pct"].is_null() && sp["rise_time_s"].is_null());
    }
    for name in [
        "smc-sp_sine_d0.100.csv",
        "sine_d0.100.png",
        "sine_d0.100.svg",
    ] {
        assert!(dir.path().join(name).is_file(), "{name} missing");
    }
    let csv = std::fs::read_to_string(dir.path().join("smc_sine_d0.050.csv")).unwrap();
    assert!(csv.starts_with("t_s,ref_rad,theta_true_rad,theta_meas_rad,"));
    assert_eq!(csv.lines().count(), 5001);
}

#[test]
fn step_smc_sp_at_the_largest_delay_has_small_overshoot_and_steady_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    ok(&[
        "compare",
        "--trajectory",
        "step",
        "--delays",
        "0.1",
        "--controllers",
        "smc-sp",
        "--out",
        out,
    ]);
    let runs = metrics(dir.path());
    let sp = run(&runs, "smc-sp", 0.1);
    assert_eq!(sp["stable"], true);
    assert!(num(sp, "overshoot_pct") <= 5.0, "{sp}");
    assert!(num(sp, "steady_state_err_deg") <= 0.1, "{sp}");
    assert!(num(sp, "rise_time_s") > 0.0 && num(sp, "settling_time_s") > 0.0);
}

#[test]
fn the_robust_smc_sp_holds_its_accuracy_on_a_mismatched_plant_where_the_papers_does_not() {
    let mismatch = "beta_e=0.7,J=1.2,Ci=3,Ce=3,gravity_torque=1.2,B=1.5";
    let compare = |config: Option<&Path>, out: &Path| {
        let mut args = vec!["compare"];
        let config_arg;
        if let Some(c) = config {
            config_arg = c.to_str().unwrap().to_owned();
            args.extend(["--config", config_arg.as_str()]);
        }
        let out_arg = out.to_str().unwrap().to_owned();
        args.extend([
            "--trajectory",
            "sine",
            "--delays",
            "0.05,0.1",
            "--controllers",
            "smc-sp",
            "--mismatch",
            mismatch,
            "--out",
            out_arg.as_str(),
        ]);
        ok(&args);
        metrics(out)
    };
    let paper = tempfile::tempdir().unwrap();
    let cfg = paper.path().join("paper.toml");
    std::fs::write(
        &cfg,
        "[controller.predictor]\ncorrection_hz = 0.0\nanchor_hz = 0.0\n[controller.adaptation]\nenabled = false\n",
    )
    .unwrap();
    let p = compare(Some(&cfg), paper.path());
    let robust = tempfile::tempdir().unwrap();
    let r = compare(None, robust.path());
    for delay in [0.05, 0.1] {
        let (rp, rr) = (run(&p, "smc-sp", delay), run(&r, "smc-sp", delay));
        assert_eq!(rp["stable"], true);
        assert_eq!(rr["stable"], true);
        assert!(num(rp, "rmse_deg") > 0.2, "paper's at {delay}: {rp}");
        assert!(num(rr, "rmse_deg") <= 0.25, "robust at {delay}: {rr}");
        assert!(
            num(rr, "rmse_deg") * 2.0 <= num(rp, "rmse_deg"),
            "robust {rr} vs paper's {rp}"
        );
    }
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn plant_replay_agrees_with_an_independent_integration() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.csv");
    let mut text = String::from("time_s,current_a\n");
    for k in 0..=1000 {
        let t = k as f64 * 1e-3;
        let u = 0.006 * (2.0 * std::f64::consts::PI * 2.0 * t).sin()
            + if t > 0.5 { -0.003 } else { 0.002 };
        text.push_str(&format!("{t},{u}\n"));
    }
    std::fs::write(&input, text).unwrap();
    let ours = dir.path().join("ours.csv");
    let config = repo_root().join("config/ehsd.toml");
    ok(&[
        "plant",
        "--input",
        input.to_str().unwrap(),
        "--output",
        ours.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    let theirs = dir.path().join("theirs.csv");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/independent_plant.py");
    let py = Command::new("python3")
        .arg(&script)
        .arg(&config)
        .arg(&input)
        .arg(&theirs)
        .output();
    let py = py.expect("python3 is needed for this test (the CI script installs it with scipy)");
    assert!(
        py.status.success(),
        "independent integration failed (needs python3 with scipy: `pip install scipy`): {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let read = |p: &Path| -> Vec<Vec<f64>> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let (a, b) = (read(&ours), read(&theirs));
    assert_eq!(a.len(), 1001);
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x[1] - y[1]).abs())
        .fold(0.0, f64::max);
    let travel = a.iter().map(|x| x[1].abs()).fold(0.0, f64::max);
    assert!(travel > 0.1, "profile should move the joint: {travel} rad");
    assert!(
        worst < 1e-4,
        "replay differs from the independent integration by {worst} rad"
    );
}

#[test]
fn bad_arguments_and_files_give_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["compare", "--controllers", "lqr", "--out", out],
            "unknown controller 'lqr'",
        ),
        (
            vec!["compare", "--delays", "0,abc", "--out", out],
            "'abc' is not a number",
        ),
        (vec!["compare", "--delays", "-1", "--out", out], "outside"),
        (
            vec!["compare", "--mismatch", "beta=2", "--out", out],
            "unknown [plant] key 'beta'",
        ),
        (
            vec!["compare", "--trajectory", "zigzag", "--out", out],
            "zigzag",
        ),
        (
            vec![
                "compare",
                "--trajectory",
                "/nonexistent/path.csv",
                "--out",
                out,
            ],
            "/nonexistent/path.csv",
        ),
        (
            vec![
                "compare",
                "--config",
                "/nonexistent/ehsd.toml",
                "--out",
                out,
            ],
            "/nonexistent/ehsd.toml: cannot read",
        ),
        (
            vec!["compare", "--duration", "nan", "--out", out],
            "--duration",
        ),
        (
            vec!["plant", "--input", "/nonexistent/in.csv", "--output", out],
            "/nonexistent/in.csv",
        ),
    ];
    for (args, expect) in cases {
        let o = ehs_sim(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} should fail");
        assert!(
            err.contains(expect),
            "{args:?}: expected '{expect}' in: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{args:?}: not one line: {err}"
        );
    }
    let bad_cfg = dir.path().join("bad.toml");
    std::fs::write(&bad_cfg, "[plant]\nJ = 1.0\nbeta_e = -3\n").unwrap();
    let o = ehs_sim(&[
        "compare",
        "--config",
        bad_cfg.to_str().unwrap(),
        "--out",
        out,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml:3:") && err.contains("beta_e"),
        "{err}"
    );
    let bad_csv = dir.path().join("bad.csv");
    std::fs::write(&bad_csv, "time_s,current_a\n0,0\n0.2,0\n0.1,0\n").unwrap();
    let o = ehs_sim(&[
        "plant",
        "--input",
        bad_csv.to_str().unwrap(),
        "--output",
        out,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.csv:4: time_s not increasing"), "{err}");
}
