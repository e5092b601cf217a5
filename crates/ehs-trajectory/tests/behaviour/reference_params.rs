use std::path::PathBuf;

use ehs_trajectory::{
    CsvOptions, CsvPath, Gait, RefSample, ReferenceParams, Shape, Sine, Steps, Trajectory,
    TrajectoryError, TrajectorySpec,
};
use serde::Deserialize;

use crate::common::{TempFile, grid};

#[derive(Deserialize)]
struct Config {
    reference: ReferenceParams,
}

fn parse(toml_text: &str) -> Result<ReferenceParams, toml::de::Error> {
    toml::from_str::<Config>(toml_text).map(|c| c.reference)
}

const DOCUMENTED: &str = r#"
[reference]
trajectory = "sine"          # sine | step | gait | excitation | path/to/file.csv
sine_offset_deg = 10.0
sine_amplitude_deg = 20.0
sine_frequency_hz = 1.0
step_initial_deg = 0.0
step_targets_deg = [20.0, -10.0, 10.0]   # one target per step
step_interval_s = 2.0
step_transition_s = 0.3
gait_period_s = 1.0
gait_scale = 1.0
excitation_center_deg = 12.5
excitation_amplitude_deg = 25.0
excitation_min_frequency_hz = 0.2
excitation_max_frequency_hz = 6.0
excitation_duration_s = 44.0
excitation_fade_s = 2.0
csv_smoothing_s = 0.05
csv_time_scale = false
blend_s = 1.0
phase_offset = 0.0
"#;

#[test]
fn documented_section_equals_the_defaults() {
    assert_eq!(parse(DOCUMENTED).unwrap(), ReferenceParams::default());
    assert_eq!(parse("[reference]\n").unwrap(), ReferenceParams::default());
    assert!(ReferenceParams::default().validate().is_ok());
}

#[test]
fn missing_keys_default_and_unknown_keys_are_rejected() {
    let p = parse("[reference]\ntrajectory = \"gait\"\ngait_scale = 0.5\n").unwrap();
    assert_eq!(p.trajectory, TrajectorySpec::Gait);
    assert_eq!(p.gait_scale, 0.5);
    assert_eq!(p.blend_s, 1.0);
    let err = parse("[reference]\nsine_amplitude = 5.0\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("sine_amplitude"), "{err}");
    let err = parse("[reference]\ntrajectory = \"ramp\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("unknown trajectory `ramp`"), "{err}");
}

#[test]
fn trajectory_names_parse() {
    assert_eq!(
        "sine".parse::<TrajectorySpec>().unwrap(),
        TrajectorySpec::Sine
    );
    assert_eq!(
        "step".parse::<TrajectorySpec>().unwrap(),
        TrajectorySpec::Step
    );
    assert_eq!(
        "gait".parse::<TrajectorySpec>().unwrap(),
        TrajectorySpec::Gait
    );
    assert_eq!(
        "excitation".parse::<TrajectorySpec>().unwrap(),
        TrajectorySpec::Excitation
    );
    assert_eq!(
        "paths/walk.CSV".parse::<TrajectorySpec>().unwrap(),
        TrajectorySpec::Csv(PathBuf::from("paths/walk.CSV"))
    );
    for bad in ["Sine", "steps", "Excitation", "walk.txt", ".csv", ""] {
        let err = bad.parse::<TrajectorySpec>().unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "unknown trajectory `{bad}`: expected sine, step, gait, excitation or a path ending in .csv"
            )
        );
    }
}

type Edit = fn(&mut ReferenceParams);

/// Each edit of the defaults is refused with its key and reason.
fn check_refusals(cases: &[(Edit, &str, &str)]) {
    for &(edit, key, reason) in cases {
        let mut p = ReferenceParams::default();
        edit(&mut p);
        let err = p.validate().unwrap_err();
        assert_eq!((err.key, err.reason.as_str()), (key, reason));
    }
}

#[test]
fn validate_names_the_key_and_the_reason_for_sine_and_steps() {
    check_refusals(&[
        (
            |p| p.sine_offset_deg = f64::NAN,
            "sine_offset_deg",
            "must be finite, got NaN",
        ),
        (
            |p| p.sine_offset_deg = 121.0,
            "sine_offset_deg",
            "must be within ±120 deg, got 121",
        ),
        (
            |p| p.sine_amplitude_deg = -1.0,
            "sine_amplitude_deg",
            "must be >= 0, got -1",
        ),
        (
            |p| p.sine_amplitude_deg = 111.0,
            "sine_amplitude_deg",
            "offset 10 ± amplitude 111 deg exceeds the 120 deg limit",
        ),
        (
            |p| p.sine_frequency_hz = 0.0,
            "sine_frequency_hz",
            "must be > 0, got 0",
        ),
        (
            |p| p.sine_frequency_hz = 25.0,
            "sine_frequency_hz",
            "must be in (0, 20], got 25",
        ),
        (
            |p| p.step_initial_deg = -130.0,
            "step_initial_deg",
            "must be within ±120 deg, got -130",
        ),
        (
            |p| p.step_targets_deg.clear(),
            "step_targets_deg",
            "must list at least one target",
        ),
        (
            |p| p.step_targets_deg[1] = f64::INFINITY,
            "step_targets_deg",
            "target 2: must be finite, got inf",
        ),
        (
            |p| p.step_interval_s = -1.0,
            "step_interval_s",
            "must be > 0, got -1",
        ),
        (
            |p| p.step_transition_s = 0.0,
            "step_transition_s",
            "must be >= 0.001, got 0",
        ),
        (
            |p| p.step_transition_s = 2.5,
            "step_transition_s",
            "must be <= step_interval_s (2), got 2.5",
        ),
    ]);
}

#[test]
fn validate_names_the_key_and_the_reason_for_gait_excitation_and_csv() {
    check_refusals(&[
        (
            |p| p.gait_period_s = 0.01,
            "gait_period_s",
            "must be >= 0.05, got 0.01",
        ),
        (|p| p.gait_scale = 0.0, "gait_scale", "must be > 0, got 0"),
        (
            |p| p.gait_scale = 3.0,
            "gait_scale",
            "must be in (0, 2], got 3",
        ),
        (
            |p| p.excitation_center_deg = 130.0,
            "excitation_center_deg",
            "must be within ±120 deg, got 130",
        ),
        (
            |p| p.excitation_amplitude_deg = -5.0,
            "excitation_amplitude_deg",
            "must be > 0, got -5",
        ),
        (
            |p| p.excitation_amplitude_deg = 110.0,
            "excitation_amplitude_deg",
            "center 12.5 ± amplitude 110 deg exceeds the 120 deg limit",
        ),
        (
            |p| p.excitation_max_frequency_hz = 30.0,
            "excitation_max_frequency_hz",
            "must be <= 20, got 30",
        ),
        (
            |p| p.excitation_duration_s = 5.0,
            "excitation_duration_s",
            "must be >= 9, got 5",
        ),
        (
            |p| p.csv_smoothing_s = 0.0,
            "csv_smoothing_s",
            "must be >= 0.001, got 0",
        ),
        (
            |p| p.csv_smoothing_s = 2.0,
            "csv_smoothing_s",
            "must be <= 1, got 2",
        ),
        (
            |p| p.blend_s = f64::NAN,
            "blend_s",
            "must be finite, got NaN",
        ),
    ]);
}

#[test]
fn limits_are_inclusive_and_consistent_with_the_constructors() {
    let p = ReferenceParams {
        sine_offset_deg: -60.0,
        sine_amplitude_deg: 60.0,
        sine_frequency_hz: 20.0,
        step_initial_deg: 120.0,
        step_targets_deg: vec![-120.0],
        step_transition_s: 2.0,
        gait_period_s: 0.05,
        gait_scale: 2.0,
        blend_s: 0.001,
        ..ReferenceParams::default()
    };
    assert!(p.validate().is_ok());
    for spec in [
        TrajectorySpec::Sine,
        TrajectorySpec::Step,
        TrajectorySpec::Gait,
        TrajectorySpec::Excitation,
    ] {
        assert!(spec.build(&p).is_ok(), "{spec:?}");
        assert!(spec.build_blended(&p, 0.0).is_ok(), "{spec:?}");
    }
}

#[test]
fn builds_the_selected_trajectory_in_radians() {
    let p = ReferenceParams::default();
    let built = TrajectorySpec::Sine.build(&p).unwrap();
    let direct = Sine::new(10f64.to_radians(), 20f64.to_radians(), 1.0).unwrap();
    for t in grid(0.0, 2.0, 50) {
        assert_eq!(built.sample(t), direct.sample(t));
    }

    let built = TrajectorySpec::Step.build(&p).unwrap();
    let direct = Steps::evenly_spaced(
        0.0,
        [20f64, -10.0, 10.0].map(f64::to_radians),
        2.0,
        0.3,
        Shape::Septic,
    )
    .unwrap();
    for t in grid(0.0, 7.0, 700) {
        assert_eq!(built.sample(t), direct.sample(t));
    }
    assert_eq!(built.sample(0.85), RefSample::at_rest(20f64.to_radians()));
    assert!((built.nominal_duration_s() - 6.5).abs() < 1e-12);

    let built = TrajectorySpec::Gait.build(&p).unwrap();
    let direct = Gait::new(1.0, 1.0).unwrap();
    assert_eq!(built.sample(0.37), direct.sample(0.37));

    let file = TempFile::new("spec.csv", "time_s,angle_rad\n0,0\n1,0.2\n2,0.1\n3,0\n");
    let spec: TrajectorySpec = file.0.to_str().unwrap().parse().unwrap();
    let built = spec.build(&p).unwrap();
    let direct = CsvPath::load(&file.0, &CsvOptions::default()).unwrap();
    assert_eq!(built.sample(1.5), direct.sample(1.5));
    assert!((built.nominal_duration_s() - 3.1).abs() < 1e-12);
}

#[test]
fn build_rejects_invalid_params_and_missing_files() {
    let p = ReferenceParams {
        gait_scale: -1.0,
        ..ReferenceParams::default()
    };
    match TrajectorySpec::Sine.build(&p) {
        Err(TrajectoryError::Invalid(e)) => assert_eq!(e.key, "gait_scale"),
        other => panic!(
            "expected Invalid, got {:?}",
            other.map(|t| t.nominal_duration_s())
        ),
    }
    let spec = TrajectorySpec::Csv(PathBuf::from("/nonexistent/ehs/path.csv"));
    let err = spec.build(&ReferenceParams::default()).err().unwrap();
    assert!(
        err.to_string().starts_with("/nonexistent/ehs/path.csv: "),
        "{err}"
    );
}

#[test]
fn build_blended_starts_at_rest_from_the_current_angle() {
    let p = ReferenceParams {
        trajectory: TrajectorySpec::Gait,
        ..ReferenceParams::default()
    };
    let traj = p.trajectory.build_blended(&p, -0.2).unwrap();
    assert_eq!(traj.sample(0.0), RefSample::at_rest(-0.2));
    let gait = Gait::new(1.0, 1.0).unwrap();
    assert_eq!(traj.sample(1.5), gait.sample(1.5));
    assert_eq!(traj.nominal_duration_s(), 2.0);
}
