//! Property: every trajectory built from valid parameters is finite for every finite t >= 0.

use ehs_trajectory::{
    Blend, CsvOptions, CsvPath, Excitation, Gait, RefSample, ReferenceParams, Shape, Sine, Step,
    Steps, Trajectory, TrajectorySpec,
};
use proptest::prelude::*;
use std::fmt::Write as _;

/// Any finite t >= 0, from subnormal to f64::MAX, plus ordinary run times.
fn any_time() -> impl Strategy<Value = f64> {
    use proptest::num::f64::{NORMAL, POSITIVE, SUBNORMAL, ZERO};
    prop_oneof![POSITIVE | NORMAL | SUBNORMAL | ZERO, 0.0..100.0f64]
}

fn angle() -> impl Strategy<Value = f64> {
    -2.0..2.0f64
}

/// The default excitation, built once (its construction scans the whole path).
fn excitation() -> &'static Excitation {
    static EXCITATION: std::sync::OnceLock<Excitation> = std::sync::OnceLock::new();
    EXCITATION
        .get_or_init(|| Excitation::new(&ReferenceParams::default().excitation_settings()).unwrap())
}

fn assert_finite(s: RefSample) -> Result<(), TestCaseError> {
    prop_assert!(
        s.pos_rad.is_finite()
            && s.vel_rad_s.is_finite()
            && s.acc_rad_s2.is_finite()
            && s.jerk_rad_s3.is_finite(),
        "{s:?}"
    );
    Ok(())
}

proptest! {
    #[test]
    fn sine_is_finite(offset in -1.0..1.0f64, amp in 0.0..1.0f64, f in 1e-3..=20.0f64,
                      t in any_time()) {
        assert_finite(Sine::new(offset, amp, f).unwrap().sample(t))?;
    }

    #[test]
    fn steps_are_finite(initial in angle(), targets in prop::collection::vec(angle(), 1..8),
                        interval in 1e-3..10.0f64, fraction in 0.0..=1.0f64,
                        minimum_jerk in any::<bool>(), t in any_time()) {
        let transition = (interval * fraction).max(1e-3);
        let shape = if minimum_jerk { Shape::MinimumJerk } else { Shape::Septic };
        let steps = Steps::evenly_spaced(initial, targets, interval, transition, shape).unwrap();
        assert_finite(steps.sample(t))?;
        prop_assert!(steps.nominal_duration_s().is_finite());
    }

    #[test]
    fn explicit_steps_are_finite(gaps in prop::collection::vec((1e-3..5.0f64, angle()), 1..8),
                                 t in any_time()) {
        let mut time_s = 0.0;
        let steps: Vec<Step> = gaps.iter().map(|&(gap, target_rad)| {
            time_s += gap;
            Step { time_s, target_rad }
        }).collect();
        let steps = Steps::new(0.0, steps, 1e-3, Shape::Septic, 0.0).unwrap();
        assert_finite(steps.sample(t))?;
    }

    #[test]
    fn gait_is_finite(period in 0.05..10.0f64, scale in 1e-3..=2.0f64, t in any_time()) {
        assert_finite(Gait::new(period, scale).unwrap().sample(t))?;
    }

    #[test]
    fn excitation_is_finite(t in any_time()) {
        assert_finite(excitation().sample(t))?;
    }

    #[test]
    fn blend_is_finite(from in angle(), duration in 1e-3..5.0f64, f in 1e-3..=20.0f64,
                       t in any_time()) {
        let blend = Blend::new(from, duration, Sine::new(0.1, 0.5, f).unwrap()).unwrap();
        assert_finite(blend.sample(t))?;
    }

    #[test]
    fn csv_path_is_finite(rows in prop::collection::vec((1e-6..1.0f64, angle()), 4..40),
                          start in 0.0..1.0f64, t in any_time()) {
        let mut text = String::from("time_s,angle_rad\n");
        let mut time_s = start;
        for (gap, angle) in &rows {
            writeln!(text, "{time_s},{angle}").unwrap();
            time_s += gap;
        }
        // Skip the rare case where rounding through text brings two times under 1 µs apart.
        let options = CsvOptions { time_scale: true, ..CsvOptions::default() };
        if let Ok(path) = CsvPath::parse("prop.csv", &text, &options) {
            assert_finite(path.sample(t))?;
        }
    }

    #[test]
    fn configured_trajectories_are_finite(offset in -60.0..60.0f64, amp in 0.0..60.0f64,
                                          f in 1e-3..=20.0f64, period in 0.05..5.0f64,
                                          scale in 1e-3..=2.0f64, from in angle(),
                                          t in any_time()) {
        let p = ReferenceParams {
            sine_offset_deg: offset,
            sine_amplitude_deg: amp,
            sine_frequency_hz: f,
            gait_period_s: period,
            gait_scale: scale,
            ..ReferenceParams::default()
        };
        for spec in [TrajectorySpec::Sine, TrajectorySpec::Step, TrajectorySpec::Gait] {
            assert_finite(spec.build_blended(&p, from).unwrap().sample(t))?;
        }
    }
}
