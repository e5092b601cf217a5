use std::f64::consts::{PI, TAU};

use ehs_trajectory::{Sine, Trajectory, TrajectoryError};

use crate::common::{H, assert_derivatives_match, grid};

#[test]
fn exact_values_at_quarter_periods() {
    let (offset, amp) = (10f64.to_radians(), 20f64.to_radians());
    let sine = Sine::new(offset, amp, 1.0).unwrap();
    let w = TAU;
    let at0 = sine.sample(0.0);
    assert_eq!(at0.pos_rad, offset);
    assert!((at0.vel_rad_s - amp * w).abs() < 1e-12);
    assert_eq!(at0.acc_rad_s2, 0.0);
    assert!((at0.jerk_rad_s3 + amp * w.powi(3)).abs() < 1e-9);

    let peak = sine.sample(0.25);
    assert!((peak.pos_rad - (offset + amp)).abs() < 1e-15);
    assert!(peak.vel_rad_s.abs() < 1e-12);
    assert!((peak.acc_rad_s2 + amp * w * w).abs() < 1e-12);
    assert!(peak.jerk_rad_s3.abs() < 1e-9);

    let trough = sine.sample(0.75);
    assert!((trough.pos_rad - (offset - amp)).abs() < 1e-15);
    assert_eq!(sine.nominal_duration_s(), 1.0);
}

#[test]
fn keeps_its_phase_over_long_runs() {
    let sine = Sine::new(0.0, 0.5, 1.0).unwrap();
    // Eleven days at 1 kHz: the phase must not have drifted.
    let s = sine.sample(1e6 + 0.25);
    assert!((s.pos_rad - 0.5).abs() < 1e-9, "{s:?}");
}

#[test]
fn derivatives_match_finite_differences() {
    for f in [0.3, 1.0, 20.0] {
        let sine = Sine::new(0.2, 0.6, f).unwrap();
        assert_derivatives_match(&sine, &grid(H, 2.0 / f, 997), 1e-5);
    }
}

#[test]
fn negative_time_is_treated_as_zero() {
    let sine = Sine::new(0.2, 0.6, 2.0).unwrap();
    assert_eq!(sine.sample(-1.0), sine.sample(0.0));
    assert_eq!(sine.sample(f64::NAN), sine.sample(0.0));
}

#[test]
fn rejects_invalid_parameters() {
    let key = |r: Result<Sine, TrajectoryError>| match r {
        Err(TrajectoryError::Invalid(e)) => e.key,
        other => panic!("expected Invalid, got {other:?}"),
    };
    assert_eq!(key(Sine::new(f64::NAN, 0.1, 1.0)), "offset_rad");
    assert_eq!(key(Sine::new(0.0, -0.1, 1.0)), "amplitude_rad");
    assert_eq!(key(Sine::new(1.5, 0.7, 1.0)), "amplitude_rad"); // 126 deg peak
    assert_eq!(key(Sine::new(0.0, 0.1, 0.0)), "frequency_hz");
    assert_eq!(key(Sine::new(0.0, 0.1, 21.0)), "frequency_hz");
    assert_eq!(key(Sine::new(0.0, 0.1, f64::INFINITY)), "frequency_hz");
    let err = Sine::new(0.0, 0.1, -1.0).unwrap_err();
    assert_eq!(err.to_string(), "frequency_hz: must be > 0, got -1");
    assert!(Sine::new(PI / 3.0, PI / 3.0, 20.0).is_ok()); // exactly 120 deg peak
}
