use ehs_trajectory::{RefSample, Shape, Step, Steps, Trajectory, TrajectoryError};

use crate::common::{H, assert_continuous_to_jerk, assert_derivatives_match, grid, jumps_at};

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// The default config's steps: 0 -> 20, -10, 10 deg, every 2 s from 0.5 s, 0.25 s long.
fn default_steps(shape: Shape) -> Steps {
    Steps::evenly_spaced(0.0, [deg(20.0), deg(-10.0), deg(10.0)], 2.0, 0.25, shape).unwrap()
}

/// Every transition start and end of `default_steps`.
const BOUNDARIES: [f64; 6] = [0.5, 0.75, 2.5, 2.75, 4.5, 4.75];

#[test]
fn reaches_each_target_and_holds_it() {
    let steps = default_steps(Shape::Septic);
    assert_eq!(steps.sample(0.0), RefSample::at_rest(0.0));
    assert_eq!(steps.sample(0.5), RefSample::at_rest(0.0));
    for (end, next_start, target) in [(0.75, 2.5, 20.0), (2.75, 4.5, -10.0)] {
        for t in grid(end, next_start, 50) {
            assert_eq!(steps.sample(t), RefSample::at_rest(deg(target)), "t = {t}");
        }
    }
    assert_eq!(steps.sample(4.75), RefSample::at_rest(deg(10.0)));
    assert_eq!(steps.sample(1e9), RefSample::at_rest(deg(10.0)));
    assert!((steps.nominal_duration_s() - 6.5).abs() < 1e-12);
}

#[test]
fn moves_monotonically_and_passes_the_midpoint_halfway() {
    let steps = default_steps(Shape::Septic);
    let mid = steps.sample(0.625);
    assert!((mid.pos_rad - deg(10.0)).abs() < 1e-12);
    let mut previous = 0.0;
    for t in grid(0.5, 0.75, 200) {
        let s = steps.sample(t);
        assert!(s.pos_rad >= previous && s.vel_rad_s >= 0.0, "t = {t}");
        previous = s.pos_rad;
    }
}

#[test]
fn derivatives_match_finite_differences_across_boundaries() {
    for shape in [Shape::Septic, Shape::MinimumJerk] {
        let steps = default_steps(shape);
        let mut times = grid(H, 6.5, 3001);
        for b in BOUNDARIES {
            times.extend([b - 2.0 * H, b - H / 2.0, b, b + H / 2.0, b + 2.0 * H]);
        }
        // At a boundary the central difference of acc sees the jump of the 4th derivative
        // (septic) or of the jerk itself (minimum jerk); the tolerance covers the former.
        if shape == Shape::Septic {
            assert_derivatives_match(&steps, &times, 1e-4);
        } else {
            assert_derivatives_match(&steps, &grid(0.51, 0.74, 500), 1e-4);
        }
    }
}

#[test]
fn septic_steps_are_continuous_up_to_jerk_at_every_boundary() {
    let steps = default_steps(Shape::Septic);
    for b in BOUNDARIES {
        assert_continuous_to_jerk(&steps, b, (0.0, 6.5));
    }
}

#[test]
fn minimum_jerk_jerk_jumps_at_the_ends() {
    let steps = default_steps(Shape::MinimumJerk);
    // 60 * delta / T^3 with delta = 20 deg, T = 0.25 s.
    let expected = 60.0 * deg(20.0) / 0.25_f64.powi(3);
    for b in [0.5, 0.75] {
        let jumps = jumps_at(&steps, b);
        assert!(
            jumps[0] < 1e-12 && jumps[1] < 1e-9 && jumps[2] < 1e-6,
            "{jumps:?}"
        );
        assert!((jumps[3] - expected).abs() < 1e-3 * expected, "{jumps:?}");
    }
}

#[test]
fn touching_transitions_are_accepted_and_smooth() {
    let steps = Steps::evenly_spaced(0.0, [0.3, -0.3, 0.1], 0.4, 0.4, Shape::Septic).unwrap();
    for b in [0.1, 0.5, 0.9, 1.3] {
        assert_continuous_to_jerk(&steps, b, (0.0, 1.5));
    }
    assert_derivatives_match(&steps, &grid(H, 1.5, 1500), 1e-4);
}

#[test]
fn explicit_steps_with_settle_time() {
    let steps = Steps::new(
        0.1,
        [
            Step {
                time_s: 0.0,
                target_rad: 0.4,
            },
            Step {
                time_s: 3.0,
                target_rad: 0.2,
            },
        ],
        0.5,
        Shape::Septic,
        1.0,
    )
    .unwrap();
    assert_eq!(steps.sample(0.0), RefSample::at_rest(0.1));
    assert_eq!(steps.sample(0.5), RefSample::at_rest(0.4));
    assert_eq!(steps.sample(3.5), RefSample::at_rest(0.2));
    assert_eq!(steps.nominal_duration_s(), 4.5);
}

#[test]
fn rejects_overlapping_and_unsorted_steps() {
    let at = |time_s: f64| Step {
        time_s,
        target_rad: 0.1,
    };
    let err = Steps::new(0.0, [at(1.0), at(1.2)], 0.25, Shape::Septic, 0.0).unwrap_err();
    assert!(
        matches!(err, TrajectoryError::StepsOverlap { step: 2, .. }),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        "step 2 at 1.2 s starts before the previous transition ends at 1.25 s"
    );
    let err = Steps::new(0.0, [at(2.0), at(1.0)], 0.25, Shape::Septic, 0.0).unwrap_err();
    assert!(
        matches!(err, TrajectoryError::StepsOverlap { step: 2, .. }),
        "{err:?}"
    );
}

#[test]
fn rejects_invalid_parameters() {
    let key = |r: Result<Steps, TrajectoryError>| match r {
        Err(TrajectoryError::Invalid(e)) => e.key,
        other => panic!("expected Invalid, got {other:?}"),
    };
    let one = [Step {
        time_s: 1.0,
        target_rad: 0.2,
    }];
    assert_eq!(key(Steps::new(0.0, [], 0.25, Shape::Septic, 0.0)), "steps");
    assert_eq!(
        key(Steps::new(3.0, one, 0.25, Shape::Septic, 0.0)),
        "initial_rad"
    );
    assert_eq!(
        key(Steps::new(0.0, one, 0.0005, Shape::Septic, 0.0)),
        "transition_s"
    );
    assert_eq!(
        key(Steps::new(0.0, one, 0.25, Shape::Septic, -1.0)),
        "settle_s"
    );
    let far = [Step {
        time_s: 1.0,
        target_rad: 2.2,
    }];
    let err = Steps::new(0.0, far, 0.25, Shape::Septic, 0.0).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("steps: step 1: target_rad must be within"),
        "{err}"
    );
    let late = [Step {
        time_s: f64::NAN,
        target_rad: 0.2,
    }];
    let err = Steps::new(0.0, late, 0.25, Shape::Septic, 0.0).unwrap_err();
    assert_eq!(
        err.to_string(),
        "steps: step 1: time_s must be finite, got NaN"
    );
    assert_eq!(
        key(Steps::evenly_spaced(0.0, [0.1], 1.0, 1.5, Shape::Septic)),
        "transition_s"
    );
    assert_eq!(
        key(Steps::evenly_spaced(0.0, [0.1], 0.0, 0.25, Shape::Septic)),
        "interval_s"
    );
}
