//! Properties of CSV paths over random files: they never leave the samples' range, and no
//! input, however malformed, makes loading or sampling panic.

use std::fmt::Write as _;

use ehs_trajectory::{CsvOptions, CsvPath, PathLimits, Trajectory};
use proptest::prelude::*;

/// Limits no random path can exceed, time scaling on: every well-formed file builds.
fn permissive() -> CsvOptions {
    CsvOptions {
        limits: PathLimits {
            velocity_max_rad_s: 1e9,
            acceleration_max_rad_s2: 1e12,
            ..PathLimits::default()
        },
        time_scale: true,
        ..CsvOptions::default()
    }
}

/// A gap between rows: mostly ordinary, sometimes far shorter than the smoothing window.
fn gap() -> impl Strategy<Value = f64> {
    prop_oneof![3 => 1e-3..1.0f64, 1 => 1e-5..1e-3f64]
}

/// An angle: random, or a repeat of a few levels (holds and steps, where a spline
/// overshoots most).
fn angle() -> impl Strategy<Value = f64> {
    prop_oneof![2 => -1.5..1.5f64, 1 => prop::sample::select(vec![-0.3, 0.0, 0.35, 1.2])]
}

proptest! {
    #[test]
    fn never_leaves_the_range_of_its_samples(
        rows in prop::collection::vec((gap(), angle()), 2..60),
        smoothing_s in 1e-3..0.2f64,
        probes in prop::collection::vec(0.0..1.0f64, 200),
    ) {
        let mut text = String::from("time_s,angle_rad\n");
        let mut time_s = 0.0;
        for (gap, angle) in &rows {
            writeln!(text, "{time_s},{angle}").unwrap();
            time_s += gap;
        }
        let options = CsvOptions { smoothing_s, ..permissive() };
        let path = CsvPath::parse("prop.csv", &text, &options).unwrap();
        let lo = rows.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
        let hi = rows.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max);
        // The requirement is 0.5 deg; the construction keeps it to rounding.
        let tolerance = 1e-9_f64.min(0.5_f64.to_radians());
        let end = path.nominal_duration_s();
        let times = probes.iter().map(|p| p * end).chain((0..=2000).map(|i| end * f64::from(i) / 2000.0));
        for t in times {
            let s = path.sample(t);
            prop_assert!(s.pos_rad >= lo - tolerance && s.pos_rad <= hi + tolerance,
                "t = {t}: {} outside {lo}..{hi}", s.pos_rad);
            prop_assert!(s.vel_rad_s.is_finite() && s.acc_rad_s2.is_finite() && s.jerk_rad_s3.is_finite());
        }
        let p = path.peaks();
        prop_assert!(p.velocity_rad_s <= options.limits.velocity_max_rad_s);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let mut data = b"time_s,angle_rad\n".to_vec();
        data.extend_from_slice(&bytes);
        for d in [&bytes, &data] {
            if let Ok(path) = CsvPath::parse("fuzz.csv", d, &CsvOptions::default()) {
                let s = path.sample(path.nominal_duration_s() * 0.5);
                prop_assert!(s.pos_rad.is_finite() && s.jerk_rad_s3.is_finite());
            }
        }
    }

    #[test]
    fn malformed_rows_never_panic(
        rows in prop::collection::vec(
            prop::sample::select(vec![
                "0", "1", "0.5", "-1", "1e308", "-0", "nan", "inf", "1e-7", "3600.5",
                "\"2\"", "", " ", "x", "0,0", "\u{feff}", "\r",
            ]),
            0..40,
        ),
    ) {
        let mut text = String::from("time_s,angle_rad\n");
        for pair in rows.chunks(2) {
            text.push_str(&pair.join(","));
            text.push('\n');
        }
        if let Ok(path) = CsvPath::parse("rows.csv", &text, &CsvOptions::default()) {
            prop_assert!(path.sample(1.0).pos_rad.is_finite());
        }
    }
}
