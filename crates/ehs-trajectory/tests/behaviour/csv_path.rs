use std::f64::consts::TAU;
use std::fmt::Write as _;

use ehs_trajectory::{CsvOptions, CsvPath, PathLimits, RefSample, Trajectory, TrajectoryError};

use crate::common::{H, TempFile, assert_continuous_to_jerk, assert_derivatives_match, grid};

/// The default smoothing half-width, s: the path runs this late.
const W: f64 = 0.05;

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

fn parse(text: &str) -> Result<CsvPath, TrajectoryError> {
    CsvPath::parse("p.csv", text, &CsvOptions::default())
}

fn error_text(source: &str, text: impl AsRef<[u8]>) -> String {
    CsvPath::parse(source, text, &CsvOptions::default())
        .unwrap_err()
        .to_string()
}

/// The hardening issue's example: samples within 0..20 deg.
const STEP_CSV: &str = "time_s,angle_rad\n0,0\n1,0\n1.1,0.35\n3,0.35\n4,0.35\n";

#[test]
fn reproduces_a_sampled_sine_late_by_the_smoothing() {
    // From a peak (at rest) to the next peak two periods on, every 10 ms.
    let path = parse(&sampled_sine_csv(0.25, 2.25, 0.01)).unwrap();
    assert!((path.nominal_duration_s() - (2.25 + 2.0 * W)).abs() < 1e-12);
    let mut worst = [0.0_f64; 4];
    for t in grid(0.55, 1.95, 14_000) {
        let s = path.sample(t + W);
        let exact = sine_deg(t);
        let got = [s.pos_rad, s.vel_rad_s, s.acc_rad_s2, s.jerk_rad_s3];
        for k in 0..4 {
            worst[k] = worst[k].max((got[k] - exact[k]).abs());
        }
    }
    // The 100 ms window attenuates 1 Hz by 0.8 %: 3e-3 rad of 0.35. Peak derivatives are
    // 2.19 rad/s, 13.8 rad/s^2, 86.6 rad/s^3.
    assert!(worst[0] < 3.5e-3, "{worst:?}");
    assert!(
        worst[1] < 0.025 && worst[2] < 0.15 && worst[3] < 1.5,
        "{worst:?}"
    );
}

#[test]
fn the_hardening_step_file_stays_within_its_samples() {
    let options = CsvOptions {
        time_scale: true,
        ..CsvOptions::default()
    };
    let path = CsvPath::parse("step.csv", STEP_CSV, &options).unwrap();
    let end = path.nominal_duration_s();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in grid(0.0, end + 1.0, 200_000) {
        let s = path.sample(t);
        (lo, hi) = (lo.min(s.pos_rad), hi.max(s.pos_rad));
    }
    // Not -73.6 .. 137.9 deg as with the old spline: within the samples' 0 .. 0.35 rad.
    assert!(lo >= -1e-12 && hi <= 0.35 + 1e-12, "{lo} .. {hi}");
    assert_eq!(path.sample(0.0), RefSample::at_rest(0.0));
    assert_eq!(path.sample(end), RefSample::at_rest(0.35));
    // The holds in the file stay exact holds away from the corners.
    assert_eq!(path.sample(0.5), RefSample::at_rest(0.0));
    let hold = path.sample(2.5 * path.time_scale());
    assert!(
        (hold.pos_rad - 0.35).abs() < 1e-12 && hold.vel_rad_s.abs() < 1e-9,
        "{hold:?}"
    );
}

#[test]
fn a_too_fast_file_is_refused_with_its_line_unless_time_scaling_is_asked_for() {
    let err = error_text("step.csv", STEP_CSV);
    assert!(
        err.starts_with("step.csv:3: the path needs an acceleration of "),
        "{err}"
    );
    assert!(
        err.contains("acceleration_max_rad_s2 = 60 rad/s^2"),
        "{err}"
    );
    assert!(err.contains("csv_time_scale = true"), "{err}");
    let strict = CsvOptions {
        limits: PathLimits {
            velocity_max_rad_s: 2.0,
            acceleration_max_rad_s2: 1000.0,
            ..PathLimits::default()
        },
        ..CsvOptions::default()
    };
    let err = CsvPath::parse("step.csv", STEP_CSV, &strict)
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("step.csv:"), "{err}");
    assert!(
        err.contains("a speed of 4.") && err.contains("velocity_max_rad_s = 2 rad/s"),
        "{err}"
    );

    let scaled = CsvOptions {
        time_scale: true,
        ..strict
    };
    let path = CsvPath::parse("step.csv", STEP_CSV, &scaled).unwrap();
    let unscaled = CsvPath::parse(
        "step.csv",
        STEP_CSV,
        &CsvOptions {
            limits: PathLimits {
                velocity_max_rad_s: 10.0,
                acceleration_max_rad_s2: 1000.0,
                ..PathLimits::default()
            },
            ..CsvOptions::default()
        },
    )
    .unwrap();
    let s = path.time_scale();
    let v0 = unscaled.peaks().velocity_rad_s;
    assert!(
        (s - v0 / 2.0).abs() < 1e-6,
        "scale {s}, unscaled speed {v0}"
    );
    assert!(path.peaks().velocity_rad_s <= 2.0);
    assert!((path.nominal_duration_s() - s * unscaled.nominal_duration_s()).abs() < 1e-9);
    for t in grid(0.0, 5.0, 500) {
        let (a, b) = (path.sample(s * t), unscaled.sample(t));
        assert!((a.pos_rad - b.pos_rad).abs() < 1e-12);
        assert!((a.vel_rad_s * s - b.vel_rad_s).abs() < 1e-9);
        assert!((a.acc_rad_s2 * s * s - b.acc_rad_s2).abs() < 1e-7);
    }
}

#[test]
fn peaks_are_the_paths_own() {
    let path = parse(&sampled_sine_csv(0.25, 2.25, 0.02)).unwrap();
    let (mut v, mut a) = (0.0_f64, 0.0_f64);
    for t in grid(0.0, path.nominal_duration_s(), 100_000) {
        let s = path.sample(t);
        (v, a) = (v.max(s.vel_rad_s.abs()), a.max(s.acc_rad_s2.abs()));
    }
    let p = path.peaks();
    assert!(
        p.velocity_rad_s >= v && p.velocity_rad_s - v < 1e-6,
        "{p:?} vs {v}"
    );
    assert!(
        p.acceleration_rad_s2 >= a - 1e-9 && p.acceleration_rad_s2 - a < 1e-3,
        "{p:?} vs {a}"
    );
    assert!((path.sample(p.velocity_at_s).vel_rad_s.abs() - p.velocity_rad_s).abs() < 1e-9);
    assert_eq!(
        (p.angle_min_rad, p.angle_max_rad),
        (sine_deg(0.75)[0], sine_deg(0.25)[0])
    );
}

#[test]
fn derivatives_match_finite_differences_across_breakpoints() {
    let text = "time_s,angle_rad\n0,0.1\n0.2,0.13\n0.5,0.15\n0.6,0.12\n1.0,0.0\n1.3,0.05\n";
    let path = parse(text).unwrap();
    let mut times = grid(H, 1.6, 3000);
    for knot in [0.0, 0.2, 0.5, 0.6, 1.0, 1.3] {
        for edge in [knot, knot + W, knot + 2.0 * W] {
            times.extend(
                [edge - H / 2.0, edge, edge + H / 2.0]
                    .into_iter()
                    .filter(|&t| t >= H),
            );
        }
    }
    assert_derivatives_match(&path, &times, 1e-4);
}

#[test]
fn is_continuous_up_to_jerk_at_breakpoints_and_into_the_holds() {
    let text = "time_s,angle_rad\n0,0.1\n0.2,0.13\n0.5,0.15\n0.6,0.12\n1.0,0.0\n1.3,0.05\n";
    let path = parse(text).unwrap();
    for knot in [0.2, 0.5, 0.6, 1.0, 1.3] {
        for edge in [knot, knot + W, knot + 2.0 * W] {
            assert_continuous_to_jerk(&path, edge, (0.0, 1.5));
        }
    }
    assert_eq!(path.sample(0.0), RefSample::at_rest(0.1));
    assert_eq!(path.sample(1.3 + 2.0 * W), RefSample::at_rest(0.05));
    assert_eq!(path.sample(1e12), RefSample::at_rest(0.05));
}

#[test]
fn a_path_starting_late_holds_its_first_angle_and_leaves_it_smoothly() {
    let text = sampled_sine_csv(0.75, 1.75, 0.02);
    let path = parse(&text).unwrap();
    let first = sine_deg(0.75)[0];
    assert_eq!(path.sample(0.0), RefSample::at_rest(first));
    assert_eq!(path.sample(0.75), RefSample::at_rest(first));
    assert_continuous_to_jerk(&path, 0.75, (0.75, 0.9));
}

#[test]
fn loads_files_with_crlf_spaces_bom_quotes_and_blank_lines() {
    let file = TempFile::new(
        "crlf.csv",
        "\u{feff}time_s , angle_rad\r\n0, 0.0\r\n\r\n  \r\n0.1 ,0.1\r\n\"0.2\",0.15\r\n0.3,0.1\r\n",
    );
    let path = CsvPath::load(&file.0, &CsvOptions::default()).unwrap();
    assert!((path.sample(0.2 + W).pos_rad - 0.15).abs() < 0.02);
    assert!((path.nominal_duration_s() - (0.3 + 2.0 * W)).abs() < 1e-12);
}

#[test]
fn parse_errors_name_the_file_and_the_line() {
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
            "time_s,angle_rad\n0,0\n100000,0.1\n",
            "p.csv:3: time_s 100000 is beyond the 3600 s a path may last (max_duration_s)",
        ),
        (
            "time_s,angle_rad\n0,0.2\n",
            "p.csv: needs at least 2 data rows, got 1",
        ),
        (
            "time_s,angle_rad\n",
            "p.csv: needs at least 2 data rows, got 0",
        ),
        ("", "p.csv: empty, expected the header `time_s,angle_rad`"),
        (
            "\n\n  \n",
            "p.csv: empty, expected the header `time_s,angle_rad`",
        ),
    ];
    for (text, expected) in cases {
        assert_eq!(error_text("p.csv", text), expected, "{text:?}");
    }
    let over = "time_s,angle_rad\n0,0\n0.4,2.5\n";
    assert!(
        error_text("p.csv", over).starts_with("p.csv:3: angle_rad must be within ±120 deg"),
        "{}",
        error_text("p.csv", over)
    );
    assert!(parse("time_s,angle_rad\n0,0\n1,0.1\n").is_ok());
}

#[test]
fn hostile_bytes_are_refused_without_a_panic() {
    let not_utf8 = b"time_s,angle_rad\n0,0\n0.5,\xff\xfe\n".to_vec();
    assert_eq!(
        error_text("p.csv", &not_utf8),
        "p.csv:3: angle_rad is not UTF-8 text: `\u{fffd}\u{fffd}`"
    );
    let header = b"time_s,\xc3angle\n".to_vec();
    assert!(error_text("p.csv", &header).starts_with("p.csv:1: header must be"));
    // One 40 MiB line: refused by size, the message does not quote it whole.
    let mut huge = b"time_s,angle_rad\n0,".to_vec();
    huge.resize(huge.len() + (40 << 20), b'7');
    let err = error_text("p.csv", &huge);
    assert_eq!(err, "p.csv: larger than the 32 MiB a path file may have");
    let mut long_field = b"time_s,angle_rad\n0,".to_vec();
    long_field.resize(long_field.len() + 100_000, b'x');
    let err = error_text("p.csv", &long_field);
    assert!(
        err.starts_with("p.csv:2: angle_rad is not a number: `xxx") && err.len() < 120,
        "{err}"
    );
    let unterminated = "time_s,angle_rad\n0,0\n\"1,0.1\n";
    assert!(parse(unterminated).is_err());
}

#[test]
fn too_many_rows_are_refused_at_the_first_row_over() {
    let mut text = String::from("time_s,angle_rad\n");
    for i in 0..250_001 {
        writeln!(text, "{},0", f64::from(i) * 1e-3).unwrap();
    }
    let err = error_text("p.csv", &text);
    assert_eq!(
        err,
        "p.csv:250002: more than 250000 data rows: resample the path"
    );
}

#[test]
fn the_limits_band_and_duration_are_enforced() {
    let band = CsvOptions {
        limits: PathLimits {
            angle_min_rad: -0.2,
            angle_max_rad: 0.5,
            max_duration_s: 10.0,
            ..PathLimits::default()
        },
        ..CsvOptions::default()
    };
    let err = CsvPath::parse("b.csv", "time_s,angle_rad\n0,0\n1,0.6\n", &band).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("b.csv:3: angle_rad 0.6 is beyond the limit 0.5000 rad"),
        "{err}"
    );
    let err = CsvPath::parse("b.csv", "time_s,angle_rad\n0,0\n9.95,0.1\n", &band).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("b.csv:3: the path lasts 10.050 s"),
        "{err}"
    );
    let bad = CsvOptions {
        limits: PathLimits {
            velocity_max_rad_s: f64::NAN,
            ..PathLimits::default()
        },
        ..CsvOptions::default()
    };
    let err = CsvPath::parse("b.csv", STEP_CSV, &bad).unwrap_err();
    assert!(matches!(err, TrajectoryError::Invalid(_)), "{err}");
}

#[test]
fn load_errors_name_the_file() {
    let missing = std::env::temp_dir().join("ehs-trajectory-definitely-missing.csv");
    let err = CsvPath::load(&missing, &CsvOptions::default()).unwrap_err();
    assert!(matches!(err, TrajectoryError::Io { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.starts_with(&format!("{}: ", missing.display())),
        "{text}"
    );

    let file = TempFile::new("bad-line.csv", "time_s,angle_rad\n0,0\n0.1,x\n");
    let err = CsvPath::load(&file.0, &CsvOptions::default())
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        format!("{}:3: angle_rad is not a number: `x`", file.0.display())
    );
}
