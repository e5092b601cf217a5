use ehs_trajectory::{Gait, Trajectory, TrajectoryError};

use crate::common::{H, assert_continuous_to_jerk, assert_derivatives_match, grid};

/// `(phase, angle_deg)` of the minimum and maximum over one cycle.
fn extrema(gait: &Gait, period_s: f64) -> ((f64, f64), (f64, f64)) {
    let mut min = (0.0, f64::INFINITY);
    let mut max = (0.0, f64::NEG_INFINITY);
    for i in 0..10_000 {
        let phase = f64::from(i) / 10_000.0;
        let deg = gait.sample(phase * period_s).pos_rad.to_degrees();
        if deg < min.1 {
            min = (phase, deg);
        }
        if deg > max.1 {
            max = (phase, deg);
        }
    }
    (min, max)
}

#[test]
fn passes_through_the_clinical_ranges() {
    for period in [1.0, 1.25] {
        let gait = Gait::new(period, 1.0).unwrap();
        let (min, max) = extrema(&gait, period);
        assert!((min.1 + 10.0).abs() <= 1.5, "min {min:?}");
        assert!((0.45..=0.55).contains(&min.0), "min {min:?}");
        assert!((30.0..=35.0).contains(&max.1), "max {max:?}");
        assert!((0.80..=0.90).contains(&max.0), "max {max:?}");
        assert_eq!(gait.nominal_duration_s(), period);
    }
}

#[test]
fn derivatives_match_finite_differences() {
    let gait = Gait::new(1.1, 1.0).unwrap();
    assert_derivatives_match(&gait, &grid(H, 2.2, 2001), 1e-5);
}

#[test]
fn is_periodic_and_smooth_across_cycles() {
    let gait = Gait::new(0.9, 1.0).unwrap();
    for t in grid(0.0, 0.9, 37) {
        let (a, b) = (gait.sample(t), gait.sample(t + 3.0 * 0.9));
        assert!((a.pos_rad - b.pos_rad).abs() < 1e-12);
        assert!((a.jerk_rad_s3 - b.jerk_rad_s3).abs() < 1e-6);
    }
    assert_continuous_to_jerk(&gait, 0.9, (0.0, 0.9));
}

#[test]
fn scale_multiplies_the_swing_about_the_mean() {
    let full = Gait::new(1.0, 1.0).unwrap();
    let half = Gait::new(1.0, 0.5).unwrap();
    let times = grid(0.0, 1.0, 1000);
    let mean = times[..1000]
        .iter()
        .map(|&t| full.sample(t).pos_rad)
        .sum::<f64>()
        / 1000.0;
    assert!((mean.to_degrees() - 15.2).abs() < 1e-9);
    for t in times {
        let (f, h) = (full.sample(t), half.sample(t));
        assert!((h.pos_rad - mean - 0.5 * (f.pos_rad - mean)).abs() < 1e-12);
        assert!((h.jerk_rad_s3 - 0.5 * f.jerk_rad_s3).abs() < 1e-9);
    }
}

#[test]
fn rejects_invalid_parameters() {
    let key = |r: Result<Gait, TrajectoryError>| match r {
        Err(TrajectoryError::Invalid(e)) => e.key,
        other => panic!("expected Invalid, got {other:?}"),
    };
    assert_eq!(key(Gait::new(0.0, 1.0)), "period_s");
    assert_eq!(key(Gait::new(0.01, 1.0)), "period_s");
    assert_eq!(key(Gait::new(f64::NAN, 1.0)), "period_s");
    assert_eq!(key(Gait::new(1.0, 0.0)), "scale");
    assert_eq!(key(Gait::new(1.0, 2.5)), "scale");
    assert!(Gait::new(0.05, 2.0).is_ok());
}
