//! `[reference] phase_offset`: the gait and the sine start later in their cycle, the other
//! trajectories refuse it, and the checked trajectory (with the blend from any angle in
//! the band into the shifted one) still holds the limits.

use ehs_trajectory::{
    Gait, PathLimit, PathLimits, ReferenceParams, Sine, Trajectory, TrajectoryError, TrajectorySpec,
};

use crate::common::{TempFile, grid};

/// The soft band -20..45 deg of the default configuration, 5 rad/s, 60 rad/s^2.
fn default_limits() -> PathLimits {
    PathLimits {
        angle_min_rad: (-20f64).to_radians(),
        angle_max_rad: 45f64.to_radians(),
        ..PathLimits::default()
    }
}

fn params(trajectory: TrajectorySpec, phase_offset: f64) -> ReferenceParams {
    ReferenceParams {
        trajectory,
        phase_offset,
        ..ReferenceParams::default()
    }
}

/// `shifted(t)` equals `plain(t + shift_s)` (angle to jerk) over a few cycles.
fn assert_shifted(shifted: &dyn Trajectory, plain: &dyn Trajectory, shift_s: f64, end_s: f64) {
    for t in grid(0.0, end_s, 997) {
        let (a, b) = (shifted.sample(t), plain.sample(t + shift_s));
        assert!(
            (a.pos_rad - b.pos_rad).abs() < 1e-9,
            "t {t}: {a:?} vs {b:?}"
        );
        assert!((a.vel_rad_s - b.vel_rad_s).abs() < 1e-7, "t {t}");
        assert!((a.acc_rad_s2 - b.acc_rad_s2).abs() < 1e-5, "t {t}");
        assert!((a.jerk_rad_s3 - b.jerk_rad_s3).abs() < 1e-3, "t {t}");
    }
}

#[test]
fn a_shifted_gait_is_the_gait_phase_offset_cycles_later() {
    for (period, phase) in [(1.0, 0.5), (1.25, 0.25), (0.8, 0.9)] {
        let plain = Gait::new(period, 1.0).unwrap();
        let shifted = plain.clone().with_phase(phase).unwrap();
        assert_shifted(&shifted, &plain, phase * period, 3.0 * period);
        assert_eq!(shifted.nominal_duration_s(), period);
    }
    // The right leg of a bilateral gait starts at 50 % of the cycle: near peak extension
    // (about -10 deg at 51 %), where the left leg is half a cycle later.
    let left = Gait::new(1.0, 1.0).unwrap();
    let right = left.clone().with_phase(0.5).unwrap();
    let start = right.sample(0.0).pos_rad.to_degrees();
    assert!((-10.5..=-9.0).contains(&start), "{start}");
    assert!((right.sample(0.0).pos_rad - left.sample(0.5).pos_rad).abs() < 1e-12);
    assert!((right.sample(0.5).pos_rad - left.sample(0.0).pos_rad).abs() < 1e-12);
}

#[test]
fn a_shifted_sine_is_the_sine_phase_offset_cycles_later() {
    let plain = Sine::new(0.1, 0.3, 2.0).unwrap();
    let quarter = plain.clone().with_phase(0.25).unwrap();
    assert_shifted(&quarter, &plain, 0.125, 2.0);
    // A quarter cycle in, the sine starts at its peak, at rest.
    let s = quarter.sample(0.0);
    assert!(
        (s.pos_rad - 0.4).abs() < 1e-12 && s.vel_rad_s.abs() < 1e-12,
        "{s:?}"
    );
    // It keeps its phase over long runs.
    let s = quarter.sample(1e6);
    assert!((s.pos_rad - 0.4).abs() < 1e-9, "{s:?}");
    assert_eq!(plain.clone().with_phase(0.0).unwrap(), plain);
}

#[test]
fn a_phase_outside_one_cycle_is_refused() {
    for bad in [1.0, -0.1, 1.5, f64::NAN, f64::INFINITY] {
        let key = |r: Result<Gait, TrajectoryError>| match r {
            Err(TrajectoryError::Invalid(e)) => (e.key, e.reason),
            other => panic!("{bad}: expected Invalid, got {other:?}"),
        };
        let (k, reason) = key(Gait::new(1.0, 1.0).unwrap().with_phase(bad));
        assert_eq!(k, "phase", "{bad}");
        assert!(
            reason.contains("[0, 1)") || reason.contains("finite"),
            "{reason}"
        );
        assert!(Sine::new(0.0, 0.1, 1.0).unwrap().with_phase(bad).is_err());
        let e = params(TrajectorySpec::Gait, bad).validate().unwrap_err();
        assert_eq!(e.key, "phase_offset", "{bad}");
    }
}

#[test]
fn step_excitation_and_csv_refuse_a_nonzero_phase_offset() {
    let csv = TempFile::new("phase.csv", "time_s,angle_rad\n0,0\n1,0.1\n2,0.2\n3,0.1\n");
    for spec in [
        TrajectorySpec::Step,
        TrajectorySpec::Excitation,
        TrajectorySpec::Csv(csv.0.clone()),
    ] {
        let e = params(spec.clone(), 0.5).validate().unwrap_err();
        assert_eq!(e.key, "phase_offset", "{spec}");
        assert!(
            e.reason
                .starts_with("only the gait and the sine have a cycle to shift"),
            "{e}"
        );
        match spec.build_checked(&params(spec.clone(), 0.5), &default_limits()) {
            Err(TrajectoryError::Invalid(e)) => assert_eq!(e.key, "phase_offset"),
            other => panic!("{spec}: {:?}", other.map(|_| ())),
        }
        assert!(params(spec.clone(), 0.0).validate().is_ok(), "{spec}");
    }
}

#[test]
fn the_checked_shifted_gait_and_sine_hold_the_limits_blend_included() {
    let limits = default_limits();
    for spec in [TrajectorySpec::Gait, TrajectorySpec::Sine] {
        for phase in [0.0, 0.25, 0.5, 0.75] {
            let p = params(spec.clone(), phase);
            let checked = spec.build_checked(&p, &limits);
            assert!(checked.is_ok(), "{spec} at {phase}: {:?}", checked.err());
            // The trajectory it built is the shifted one.
            let plain = spec.build(&params(spec.clone(), 0.0)).unwrap();
            let period = plain.nominal_duration_s();
            assert_shifted(
                checked.unwrap().as_ref(),
                plain.as_ref(),
                phase * period,
                2.0,
            );
        }
    }
}

#[test]
fn a_shifted_sine_that_is_too_fast_is_refused_at_its_shifted_peak() {
    let limits = default_limits();
    // 20 deg at 5 Hz peaks at 10.97 rad/s at phase 0: a quarter cycle later in the
    // shifted sine's time, t = 0.15 s of its 0.2 s period.
    let mut p = params(TrajectorySpec::Sine, 0.25);
    p.sine_frequency_hz = 5.0;
    let b = match p.trajectory.build_checked(&p, &limits) {
        Err(TrajectoryError::BeyondLimits(b)) => b,
        other => panic!("{:?}", other.map(|_| ())),
    };
    assert_eq!((b.key, b.limit), ("sine_frequency_hz", PathLimit::Velocity));
    let at = b.at_s.unwrap();
    assert!((at - 0.15).abs() < 1e-12, "{at}");
    let built = p.trajectory.build(&p).unwrap();
    assert!((built.sample(at).vel_rad_s - b.demand).abs() < 1e-9);
}
