use ehs_trajectory::{Blend, Gait, RefSample, Shape, Sine, Steps, Trajectory, TrajectoryError};

use crate::common::{H, assert_continuous_to_jerk, assert_derivatives_match, grid};

fn sine() -> Sine {
    Sine::new(10f64.to_radians(), 20f64.to_radians(), 1.0).unwrap()
}

#[test]
fn starts_at_rest_at_the_current_angle() {
    let blend = Blend::new(-0.3, 1.0, sine()).unwrap();
    assert_eq!(blend.sample(0.0), RefSample::at_rest(-0.3));
    let early = blend.sample(1e-3);
    assert!(
        (early.pos_rad + 0.3).abs() < 1e-9 && early.vel_rad_s.abs() < 1e-6,
        "{early:?}"
    );
}

#[test]
fn equals_the_inner_trajectory_after_the_blend() {
    let blend = Blend::new(-0.3, 0.8, sine()).unwrap();
    for t in grid(0.8, 3.0, 100) {
        assert_eq!(blend.sample(t), sine().sample(t), "t = {t}");
    }
    assert_eq!(blend.nominal_duration_s(), 1.8);
}

#[test]
fn derivatives_match_finite_differences_through_the_blend() {
    let blend = Blend::new(-0.3, 0.8, sine()).unwrap();
    let mut times = grid(H, 2.0, 2001);
    times.extend([0.8 - H / 2.0, 0.8, 0.8 + H / 2.0]);
    assert_derivatives_match(&blend, &times, 1e-4);

    let gait = Blend::new(0.0, 1.0, Gait::new(1.0, 1.0).unwrap()).unwrap();
    assert_derivatives_match(&gait, &grid(H, 2.0, 2001), 1e-4);
}

#[test]
fn is_continuous_up_to_jerk_at_both_ends() {
    let blend = Blend::new(-0.3, 0.8, sine()).unwrap();
    assert_continuous_to_jerk(&blend, 0.8, (0.0, 1.0));
    let start = blend.sample(1e-9);
    assert!(start.jerk_rad_s3.abs() < 1e-6, "{start:?}");
}

#[test]
fn wraps_boxed_trajectories() {
    let steps = Steps::evenly_spaced(0.0, [0.2], 1.0, 0.25, Shape::Septic).unwrap();
    let inner: Box<dyn Trajectory> = Box::new(steps.clone());
    let blend = Blend::new(0.1, 0.1, inner).unwrap();
    assert_eq!(blend.sample(0.0), RefSample::at_rest(0.1));
    assert_eq!(blend.sample(0.5), steps.sample(0.5));
}

#[test]
fn rejects_invalid_parameters() {
    let key = |r: Result<Blend<Sine>, TrajectoryError>| match r {
        Err(TrajectoryError::Invalid(e)) => e.key,
        other => panic!("expected Invalid, got {other:?}"),
    };
    assert_eq!(key(Blend::new(f64::NAN, 1.0, sine())), "from_rad");
    assert_eq!(key(Blend::new(2.5, 1.0, sine())), "from_rad");
    assert_eq!(key(Blend::new(0.0, 0.0, sine())), "duration_s");
    assert_eq!(key(Blend::new(0.0, f64::INFINITY, sine())), "duration_s");
}
