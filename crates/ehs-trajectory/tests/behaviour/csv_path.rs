use std::f64::consts::TAU;
use std::fmt::Write as _;

use ehs_trajectory::{CsvPath, RefSample, Trajectory, TrajectoryError};

use crate::common::{H, TempFile, assert_continuous_to_jerk, assert_derivatives_match, grid};

/// 10 ± 20 deg at 1 Hz.
fn sine_deg(t: f64) -> [f64; 4] {
    let (a, w) = (20f64.to_radians(), TAU);
    let (s, c) = (w * t).sin_cos();
    [
        10f64.to_radians() + a * s,
        a * w * c,
        -a * w * w * s,
        -a * w * w * w * c,
    ]
}

/// The sine sampled every `dt_s` from `start_s` to `end_s`, as CSV text.
fn sampled_sine_csv(start_s: f64, end_s: f64, dt_s: f64) -> String {
    let mut text = String::from("time_s,angle_rad\n");
    let n = ((end_s - start_s) / dt_s).round() as usize;
    for i in 0..=n {
        let t = start_s + i as f64 * dt_s;
        writeln!(text, "{t},{}", sine_deg(t)[0]).unwrap();
    }
    text
}

fn error_text(source: &str, text: &str) -> String {
    CsvPath::parse(source, text).unwrap_err().to_string()
}

#[test]
fn reproduces_a_sampled_sine() {
    let path = CsvPath::parse("sine.csv", &sampled_sine_csv(0.0, 2.0, 0.01)).unwrap();
    assert_eq!(path.nominal_duration_s(), 2.0);
    // Everywhere but the last interval, where the path is brought to rest.
    let mut worst = [0.0_f64; 4];
    for t in grid(0.0, 1.99, 19_900 + 7) {
        let s = path.sample(t);
        let exact = sine_deg(t);
        let got = [s.pos_rad, s.vel_rad_s, s.acc_rad_s2, s.jerk_rad_s3];
        for k in 0..4 {
            worst[k] = worst[k].max((got[k] - exact[k]).abs());
        }
    }
    assert!(worst[0] < 1e-4, "{worst:?}");
    // Peak derivatives are 2.19 rad/s, 13.8 rad/s^2, 86.6 rad/s^3.
    assert!(
        worst[1] < 1e-3 && worst[2] < 0.05 && worst[3] < 3.0,
        "{worst:?}"
    );
}

#[test]
fn passes_through_every_sample() {
    let text = "time_s,angle_rad\n0,0.1\n0.2,0.3\n0.5,0.25\n0.6,-0.1\n1.0,0.0\n";
    let path = CsvPath::parse("points.csv", text).unwrap();
    for (t, a) in [(0.0, 0.1), (0.2, 0.3), (0.5, 0.25), (0.6, -0.1), (1.0, 0.0)] {
        assert!((path.sample(t).pos_rad - a).abs() < 1e-12, "t = {t}");
    }
}

#[test]
fn derivatives_match_finite_differences_across_knots() {
    let text = "time_s,angle_rad\n0,0.1\n0.2,0.3\n0.5,0.25\n0.6,-0.1\n1.0,0.0\n1.3,0.2\n";
    let path = CsvPath::parse("points.csv", text).unwrap();
    let mut times = grid(H, 1.5, 3000);
    for knot in [0.2, 0.5, 0.6, 1.0, 1.3] {
        times.extend([knot - H / 2.0, knot, knot + H / 2.0]);
    }
    assert_derivatives_match(&path, &times, 1e-4);
}

#[test]
fn is_continuous_up_to_jerk_at_knots_and_into_the_hold() {
    let text = "time_s,angle_rad\n0,0.1\n0.2,0.3\n0.5,0.25\n0.6,-0.1\n1.0,0.0\n1.3,0.2\n";
    let path = CsvPath::parse("points.csv", text).unwrap();
    for knot in [0.2, 0.5, 0.6, 1.0, 1.3] {
        assert_continuous_to_jerk(&path, knot, (0.0, 1.3));
    }
    assert_eq!(path.sample(1.3), RefSample::at_rest(0.2));
    assert_eq!(path.sample(1e12), RefSample::at_rest(0.2));
}

#[test]
fn a_path_starting_late_holds_its_first_angle_and_leaves_it_smoothly() {
    let text = sampled_sine_csv(0.5, 1.5, 0.02);
    let path = CsvPath::parse("late.csv", &text).unwrap();
    let first = sine_deg(0.5)[0];
    assert_eq!(path.sample(0.0), RefSample::at_rest(first));
    assert_eq!(path.sample(0.499), RefSample::at_rest(first));
    assert_continuous_to_jerk(&path, 0.5, (0.5, 0.52));
}

#[test]
fn loads_files_with_crlf_spaces_bom_and_blank_lines() {
    let file = TempFile::new(
        "crlf.csv",
        "\u{feff}time_s , angle_rad\r\n0, 0.0\r\n\r\n0.1 ,0.1\r\n0.2,0.15\r\n0.3,0.1\r\n",
    );
    let path = CsvPath::load(&file.0).unwrap();
    assert!((path.sample(0.2).pos_rad - 0.15).abs() < 1e-12);
    assert_eq!(path.nominal_duration_s(), 0.3);
}

#[test]
fn parse_errors_name_the_file_and_the_line() {
    let ok_rows = "0,0\n0.1,0.1\n0.2,0.2\n0.3,0.3\n";
    let cases = [
        (
            "time,angle\n0,0\n",
            "p.csv:1: header must be `time_s,angle_rad`, got `time,angle`",
        ),
        (
            "time_s,angle_rad,extra\n",
            "p.csv:1: header must be `time_s,angle_rad`, got `time_s,angle_rad,extra`",
        ),
        (
            "time_s,angle_rad\n0,0\n0.1,0.1\n0.2,0.1\n0.3,0.1\n0.4,0.1\n0.3,0.1\n",
            "p.csv:7: time_s not increasing (0.3 after 0.4)",
        ),
        (
            "time_s,angle_rad\n0,0\n0,0.1\n",
            "p.csv:3: time_s not increasing (0 after 0)",
        ),
        (
            "time_s,angle_rad\nNaN,0\n",
            "p.csv:2: time_s must be finite, got NaN",
        ),
        (
            "time_s,angle_rad\n0,0\n0.1,nan\n",
            "p.csv:3: angle_rad must be finite, got NaN",
        ),
        (
            "time_s,angle_rad\n0,inf\n",
            "p.csv:2: angle_rad must be finite, got inf",
        ),
        (
            "time_s,angle_rad\n0,0\nzero,1\n",
            "p.csv:3: time_s is not a number: `zero`",
        ),
        (
            "time_s,angle_rad\n0,0\n\n0.1\n",
            "p.csv:4: expected 2 fields `time_s,angle_rad`, got 1",
        ),
        (
            "time_s,angle_rad\n0,0,0\n",
            "p.csv:2: expected 2 fields `time_s,angle_rad`, got 3",
        ),
        (
            "time_s,angle_rad\n-0.5,0\n",
            "p.csv:2: time_s must be >= 0, got -0.5",
        ),
        (
            "time_s,angle_rad\n0,0\n0.0000001,0\n",
            "p.csv:3: time_s step below 0.000001 s (0.0000001 after 0)",
        ),
        (
            "time_s,angle_rad\n0,0\n0.1,0.2\n0.2,0.3\n",
            "p.csv: needs at least 4 data rows, got 3",
        ),
        ("", "p.csv: empty, expected the header `time_s,angle_rad`"),
    ];
    for (text, expected) in cases {
        assert_eq!(error_text("p.csv", text), expected, "{text:?}");
    }
    let over = format!("time_s,angle_rad\n{ok_rows}0.4,20\n");
    assert!(
        error_text("p.csv", &over).starts_with("p.csv:6: angle_rad must be within ±120 deg"),
        "{}",
        error_text("p.csv", &over)
    );
    assert!(CsvPath::parse("p.csv", &format!("time_s,angle_rad\n{ok_rows}")).is_ok());
}

#[test]
fn load_errors_name_the_file() {
    let missing = std::env::temp_dir().join("ehs-trajectory-definitely-missing.csv");
    let err = CsvPath::load(&missing).unwrap_err();
    assert!(matches!(err, TrajectoryError::Io { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.starts_with(&format!("{}: ", missing.display())),
        "{text}"
    );

    let file = TempFile::new("bad-line.csv", "time_s,angle_rad\n0,0\n0.1,x\n");
    let err = CsvPath::load(&file.0).unwrap_err().to_string();
    assert_eq!(
        err,
        format!("{}:3: angle_rad is not a number: `x`", file.0.display())
    );
}
