//! `ehs-sim compare`'s robustness inputs as a user gives them: a wrong dead time, a
//! plant from a file, measurement noise, a push, a drifting dead time; and refusals of
//! what has no effect or cannot be meant.

mod common;

use std::path::Path;

use common::{ehs_sim, metrics, num, ok, run};

/// `compare` of smc-sp on the sine at 0.1 s for 3 s with `extra` arguments into `out`.
fn sine(out: &Path, extra: &[&str]) -> Vec<serde_json::Value> {
    let dir = out.to_str().unwrap();
    let mut args = vec![
        "compare",
        "--trajectory",
        "sine",
        "--delays",
        "0.1",
        "--controllers",
        "smc-sp",
        "--duration",
        "3",
        "--out",
        dir,
    ];
    args.extend_from_slice(extra);
    ok(&args);
    metrics(out)
}

fn rmse(runs: &[serde_json::Value]) -> f64 {
    num(run(runs, "smc-sp", 0.1), "rmse_deg")
}

/// One column of a run's CSV.
fn column(path: &Path, name: &str) -> Vec<f64> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let i = r.headers().unwrap().iter().position(|h| h == name).unwrap();
    r.records()
        .map(|rec| rec.unwrap()[i].parse().unwrap())
        .collect()
}

fn stderr_of(args: &[&str]) -> String {
    let out = ehs_sim(args);
    assert!(!out.status.success(), "{args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_dead_time_factor_changes_the_plant_and_a_key_without_effect_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let nominal = sine(&dir.path().join("n"), &[]);
    let longer = sine(&dir.path().join("l"), &["--mismatch", "dead_time_s=1.05"]);
    assert_ne!(rmse(&nominal), rmse(&longer), "the plant's dead time moved");
    let e = stderr_of(&[
        "compare",
        "--mismatch",
        "rated_current=2",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.contains("does not use it"), "{e}");
}

#[test]
fn a_plant_file_sets_the_simulated_plant_and_delays_only_the_controller() {
    let dir = tempfile::tempdir().unwrap();
    let plant = dir.path().join("rig.toml");
    std::fs::write(&plant, "[plant]\nKv = 0.0115\ndead_time_s = 0.1053\n").unwrap();
    let p = plant.to_str().unwrap();
    let runs = sine(&dir.path().join("p"), &["--plant", p]);
    // The controller starts from the 0.1 s it assumes; its estimate finds the file's.
    let est = column(
        &dir.path().join("p/smc-sp_sine_d0.100.csv"),
        "dead_time_est_s",
    );
    assert_eq!(est[0], 0.1);
    assert!(
        (est[est.len() - 1] - 0.105).abs() < 1.5e-3,
        "{}",
        est[est.len() - 1]
    );
    assert!(rmse(&runs) < 0.1, "{runs:?}");
    let same = sine(&dir.path().join("q"), &["--plant", p]);
    assert_eq!(rmse(&runs), rmse(&same), "deterministic");
}

#[test]
fn noise_is_seeded_and_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let clean = sine(&dir.path().join("c"), &[]);
    let a = sine(
        &dir.path().join("a"),
        &["--noise", "angle=1e-3", "--seed", "7"],
    );
    let b = sine(
        &dir.path().join("b"),
        &["--noise", "angle=1e-3", "--seed", "7"],
    );
    let c = sine(
        &dir.path().join("d"),
        &["--noise", "angle=1e-3", "--seed", "8"],
    );
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_ne!(rmse(&a), rmse(&clean));
    let e = stderr_of(&["compare", "--noise", "speed=1"]);
    assert!(e.contains("unknown key 'speed'"), "{e}");
}

#[test]
fn a_push_moves_the_joint_and_a_table_of_torques_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let clean = sine(&dir.path().join("c"), &[]);
    let pulse = sine(
        &dir.path().join("p"),
        &["--disturbance", "pulse:t=2,torque=20,duration=0.2"],
    );
    let peak = |r: &[serde_json::Value]| num(run(r, "smc-sp", 0.1), "max_abs_err_deg");
    assert!(peak(&pulse) > 10.0 * peak(&clean), "{pulse:?}");
    let table = dir.path().join("push.csv");
    std::fs::write(&table, "time_s,torque_nm\n2,0\n2.1,20\n2.2,0\n").unwrap();
    let from_file = sine(
        &dir.path().join("t"),
        &["--disturbance", table.to_str().unwrap()],
    );
    assert!(peak(&from_file) > 10.0 * peak(&clean));
    let e = stderr_of(&["compare", "--disturbance", "pulse:t=2,torque=20"]);
    assert!(
        e.contains("needs t (s), torque (N m) and duration (s)"),
        "{e}"
    );
}

#[test]
fn a_drifting_dead_time_is_followed() {
    let dir = tempfile::tempdir().unwrap();
    let drift = sine(&dir.path().join("d"), &["--dead-time-drift", "0.003,10"]);
    assert!(rmse(&drift) < 0.5, "{drift:?}");
    let e = stderr_of(&["compare", "--dead-time-drift", "x"]);
    assert!(e.contains("--dead-time-drift"), "{e}");
}

#[test]
fn delays_must_be_whole_periods_and_given_once() {
    let e = stderr_of(&["compare", "--delays", "0.1,0.1"]);
    assert!(e.contains("given twice"), "{e}");
    let e = stderr_of(&["compare", "--delays", "0.0005"]);
    assert!(e.contains("not a whole number of control periods"), "{e}");
}

#[test]
fn a_run_that_saturates_or_trips_is_not_stable() {
    let dir = tempfile::tempdir().unwrap();
    // The paper's fixed model on a valve twice as strong as it thinks.
    let cfg = dir.path().join("paper.toml");
    std::fs::write(
        &cfg,
        "[controller.predictor]\ncorrection_hz = 0.0\nanchor_hz = 0.0\n\
         [controller.adaptation]\nenabled = false\n",
    )
    .unwrap();
    let runs = sine(
        &dir.path().join("s"),
        &["--config", cfg.to_str().unwrap(), "--mismatch", "Kv=2"],
    );
    let r = run(&runs, "smc-sp", 0.1);
    assert_eq!(r["stable"], false, "{r}");
    assert!(r["saturated_pct"].as_f64().is_some(), "{r}");
}

#[test]
fn the_run_csv_has_what_the_controller_saw_under_ehsds_names() {
    let dir = tempfile::tempdir().unwrap();
    sine(
        &dir.path().join("c"),
        &["--noise", "angle=1e-4", "--seed", "1"],
    );
    let csv = std::fs::read_to_string(dir.path().join("c/smc-sp_sine_d0.100.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for col in [
        "t_s",
        "theta_meas_rad",
        "pl_pa",
        "current_a",
        "theta_true_rad",
    ] {
        assert!(header.contains(&col), "{header:?}");
    }
}

#[test]
fn a_replay_refuses_a_profile_with_a_long_gap_instead_of_integrating_for_ever() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("gap.csv");
    std::fs::write(&input, "time_s,current_a\n0,0.001\n0.001,0.001\n100000,0\n").unwrap();
    let out = dir.path().join("out.csv");
    let e = stderr_of(&[
        "plant",
        "--input",
        input.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
    ]);
    assert!(
        e.contains("gap.csv:4:") && e.contains("more than 1 s"),
        "{e}"
    );
}
