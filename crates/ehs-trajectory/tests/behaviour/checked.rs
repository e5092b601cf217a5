//! `TrajectorySpec::build_checked`: every built-in trajectory, and the blend into it from
//! any angle in the band, held to the angle band, speed and acceleration of `PathLimits`.

use ehs_trajectory::{
    BeyondLimits, Blend, PathLimit, PathLimits, ReferenceParams, Trajectory, TrajectoryError,
    TrajectorySpec,
};
use proptest::prelude::*;

use crate::common::{TempFile, grid};

/// The path limits of the default configuration: the soft band -20..45 deg, 5 rad/s, and
/// the crate's 60 rad/s^2.
fn default_limits() -> PathLimits {
    PathLimits {
        angle_min_rad: (-20f64).to_radians(),
        angle_max_rad: 45f64.to_radians(),
        ..PathLimits::default()
    }
}

fn with(trajectory: TrajectorySpec, edit: impl FnOnce(&mut ReferenceParams)) -> ReferenceParams {
    let mut p = ReferenceParams {
        trajectory,
        ..ReferenceParams::default()
    };
    edit(&mut p);
    p
}

/// The refusal of `p` under `limits`, which must be one.
fn refusal(p: &ReferenceParams, limits: &PathLimits) -> BeyondLimits {
    match p.trajectory.build_checked(p, limits) {
        Err(TrajectoryError::BeyondLimits(b)) => b,
        Err(e) => panic!("{:?} refused for another reason: {e}", p.trajectory),
        Ok(_) => panic!("{:?} accepted", p.trajectory),
    }
}

#[test]
fn the_issues_trajectories_are_refused_naming_the_key_and_the_figure() {
    let limits = default_limits();
    let b = refusal(
        &with(TrajectorySpec::Sine, |p| p.sine_amplitude_deg = 80.0),
        &limits,
    );
    assert_eq!(
        (b.key, b.limit),
        ("sine_amplitude_deg", PathLimit::AngleMin)
    );
    assert_eq!(
        b.to_string(),
        "sine_amplitude_deg: the sine reaches -70.00 deg, below angle_min = -20 deg"
    );
    assert_eq!(
        b.reason("[limits] angle_soft_min_deg"),
        "the sine reaches -70.00 deg, below [limits] angle_soft_min_deg = -20 deg"
    );

    let b = refusal(
        &with(TrajectorySpec::Step, |p| {
            p.step_targets_deg = vec![59.0, -29.0]
        }),
        &limits,
    );
    assert_eq!((b.key, b.limit), ("step_targets_deg", PathLimit::AngleMax));
    assert_eq!(b.what, "step target 1");
    assert!((b.demand.to_degrees() - 59.0).abs() < 1e-9, "{b}");

    let fast = with(TrajectorySpec::Sine, |p| p.sine_frequency_hz = 5.0);
    let b = refusal(&fast, &limits);
    assert_eq!((b.key, b.limit), ("sine_frequency_hz", PathLimit::Velocity));
    // 2 pi 5 Hz 20 deg, exactly.
    let exact = std::f64::consts::TAU * 5.0 * 20f64.to_radians();
    assert!((b.demand - exact).abs() < 1e-12, "{b}");
    assert!(b.to_string().contains("reaches 10.97 rad/s"), "{b}");
}

#[test]
fn each_kind_names_the_key_that_sets_what_it_exceeds() {
    let limits = default_limits();
    let cases: [(ReferenceParams, &str, PathLimit); 8] = [
        (
            with(TrajectorySpec::Sine, |p| p.sine_offset_deg = -25.0),
            "sine_offset_deg",
            PathLimit::AngleMin,
        ),
        (
            with(TrajectorySpec::Sine, |p| p.sine_amplitude_deg = 40.0),
            "sine_amplitude_deg",
            PathLimit::AngleMin,
        ),
        (
            with(TrajectorySpec::Step, |p| p.step_initial_deg = 50.0),
            "step_initial_deg",
            PathLimit::AngleMax,
        ),
        (
            with(TrajectorySpec::Step, |p| p.step_transition_s = 0.1),
            "step_transition_s",
            PathLimit::Velocity,
        ),
        (
            with(TrajectorySpec::Gait, |p| p.gait_scale = 1.5),
            "gait_scale",
            PathLimit::AngleMin,
        ),
        (
            with(TrajectorySpec::Gait, |p| p.gait_period_s = 0.6),
            "gait_period_s",
            PathLimit::Velocity,
        ),
        (
            with(TrajectorySpec::Excitation, |p| {
                p.excitation_center_deg = -6.0
            }),
            "excitation_amplitude_deg",
            PathLimit::AngleMin,
        ),
        (
            with(TrajectorySpec::Sine, |p| p.blend_s = 0.2),
            "blend_s",
            PathLimit::Velocity,
        ),
    ];
    for (p, key, limit) in cases {
        let b = refusal(&p, &limits);
        assert_eq!((b.key, b.limit), (key, limit), "{b}");
    }
    // The excitation is held to the acceleration of the limits, not only to its own caps.
    let gentle = PathLimits {
        acceleration_max_rad_s2: 30.0,
        ..limits
    };
    let b = refusal(&with(TrajectorySpec::Excitation, |_| {}), &gentle);
    assert_eq!(
        (b.key, b.limit),
        ("excitation_amplitude_deg", PathLimit::Acceleration)
    );
}

#[test]
fn the_defaults_are_accepted_but_the_papers_step_is_too_sharp_for_the_acceleration_cap() {
    let limits = default_limits();
    for spec in [
        TrajectorySpec::Sine,
        TrajectorySpec::Step,
        TrajectorySpec::Gait,
        TrajectorySpec::Excitation,
    ] {
        let p = with(spec.clone(), |_| {});
        assert!(p.trajectory.build_checked(&p, &limits).is_ok(), "{spec:?}");
    }
    // The paper's 30 deg in 0.25 s: 84 sqrt(5) / 25 * 0.5236 rad / 0.0625 s^2 = 62.94 rad/s^2.
    let papers = with(TrajectorySpec::Step, |p| p.step_transition_s = 0.25);
    let b = refusal(&papers, &limits);
    assert_eq!(
        (b.key, b.limit),
        ("step_transition_s", PathLimit::Acceleration)
    );
    assert!((b.demand - 62.942_34).abs() < 1e-4, "{b}");
    let gentler = with(TrajectorySpec::Step, |p| p.step_transition_s = 0.26);
    assert!(gentler.trajectory.build_checked(&gentler, &limits).is_ok());
    // Only the checked build holds the built-ins to the limits: simulations keep them.
    assert!(papers.trajectory.build_within(&papers, &limits).is_ok());
}

#[test]
fn the_limits_are_inclusive() {
    // 10 - 30 deg reaches the band's lower end exactly.
    let limits = default_limits();
    let p = with(TrajectorySpec::Sine, |p| {
        p.sine_amplitude_deg = 30.0;
        p.sine_frequency_hz = 0.5;
    });
    assert!(p.trajectory.build_checked(&p, &limits).is_ok());
    let wider = with(TrajectorySpec::Sine, |p| {
        p.sine_amplitude_deg = 30.01;
        p.sine_frequency_hz = 0.5;
    });
    assert_eq!(refusal(&wider, &limits).limit, PathLimit::AngleMin);
    // The 30 deg step reaches 5 rad/s exactly in 35/16 * 0.5236 rad / 5 rad/s; the blend
    // ends as the first step starts, at 0.5 s.
    let limits = PathLimits {
        acceleration_max_rad_s2: 100.0,
        ..limits
    };
    let at_speed_limit = 35.0 / 16.0 * 30f64.to_radians() / 5.0;
    let p = with(TrajectorySpec::Step, |p| {
        p.step_transition_s = at_speed_limit;
        p.blend_s = 0.5;
    });
    assert!(p.trajectory.build_checked(&p, &limits).is_ok());
    let faster = ReferenceParams {
        step_transition_s: at_speed_limit * 0.999,
        ..p
    };
    assert_eq!(refusal(&faster, &limits).limit, PathLimit::Velocity);
}

#[test]
fn the_blend_into_a_csv_path_is_checked_too() {
    // The path holds 40 deg, 60 deg from the band's lower end: a 0.3 s blend from there
    // needs 35/16 * 1.047 rad / 0.3 s = 7.6 rad/s.
    let file = TempFile::new("blend.csv", "time_s,angle_rad\n0,0.6981\n1,0.6981\n");
    let spec: TrajectorySpec = file.0.to_str().unwrap().parse().unwrap();
    let p = with(spec, |p| p.blend_s = 0.3);
    let b = refusal(&p, &default_limits());
    assert_eq!((b.key, b.limit), ("blend_s", PathLimit::Velocity));
    assert!(
        b.what
            .starts_with("the blend from -20.00 deg into the path of "),
        "{b}"
    );
    let slow = ReferenceParams { blend_s: 1.0, ..p };
    assert!(
        slow.trajectory
            .build_checked(&slow, &default_limits())
            .is_ok()
    );
}

/// Largest |speed| and |acceleration| and the angle range of `t` sampled at `times`.
fn sampled(t: &dyn Trajectory, times: &[f64]) -> (f64, f64, f64, f64) {
    let mut out = (f64::INFINITY, f64::NEG_INFINITY, 0.0_f64, 0.0_f64);
    for &s in times {
        let r = t.sample(s);
        out.0 = out.0.min(r.pos_rad);
        out.1 = out.1.max(r.pos_rad);
        out.2 = out.2.max(r.vel_rad_s.abs());
        out.3 = out.3.max(r.acc_rad_s2.abs());
    }
    out
}

/// Whether `value` is within `limit` up to rounding.
fn within(value: f64, limit: f64) -> bool {
    value <= limit + 1e-9 * limit.abs().max(1.0)
}

/// Random limits: a band around 0..10 deg, speeds 1..10 rad/s, accelerations 10..120.
fn limits() -> impl Strategy<Value = PathLimits> {
    (-60.0..0.0f64, 10.0..80.0f64, 1.0..10.0f64, 10.0..120.0f64).prop_map(|(lo, hi, v, a)| {
        PathLimits {
            angle_min_rad: lo.to_radians(),
            angle_max_rad: hi.to_radians(),
            velocity_max_rad_s: v,
            acceleration_max_rad_s2: a,
            ..PathLimits::default()
        }
    })
}

/// Random parameters for every kind (the excitation short, to keep the test quick).
fn params() -> impl Strategy<Value = ReferenceParams> {
    let kind = prop::sample::select(vec![
        TrajectorySpec::Sine,
        TrajectorySpec::Step,
        TrajectorySpec::Gait,
        TrajectorySpec::Excitation,
    ]);
    let sine = (-30.0..40.0f64, 0.0..50.0f64, 0.05..5.0f64);
    let step = (
        -40.0..60.0f64,
        prop::collection::vec(-40.0..60.0f64, 1..4),
        0.5..3.0f64,
        0.05..1.0f64,
    );
    let gait = (0.3..3.0f64, 0.1..2.0f64);
    let excitation = (
        -10.0..30.0f64,
        5.0..30.0f64,
        0.2..1.0f64,
        2.0..10.0f64,
        0.3..2.0f64,
    );
    (kind, sine, step, gait, excitation, 0.1..3.0f64).prop_map(
        |(trajectory, sine, step, gait, excitation, blend_s)| ReferenceParams {
            trajectory,
            sine_offset_deg: sine.0,
            sine_amplitude_deg: sine.1,
            sine_frequency_hz: sine.2,
            step_initial_deg: step.0,
            step_targets_deg: step.1,
            step_interval_s: step.2,
            step_transition_s: step.3 * step.2,
            gait_period_s: gait.0,
            gait_scale: gait.1,
            excitation_center_deg: excitation.0,
            excitation_amplitude_deg: excitation.1,
            excitation_min_frequency_hz: excitation.2,
            excitation_max_frequency_hz: (excitation.2 * excitation.3).min(6.0),
            excitation_fade_s: excitation.4,
            excitation_duration_s: 2.0 * excitation.4 + 1.0 / excitation.2 + 1.0,
            blend_s,
            ..ReferenceParams::default()
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Sampled densely (200 000 times over the path's whole length, 20 000 times over
    /// each blend), no accepted trajectory leaves the band or the speed and acceleration
    /// limits, nor does the blend into it from either end of the band or from `from`
    /// inside it; and a refusal names a figure that sampling reaches to within 0.1 %.
    #[test]
    fn accepted_trajectories_stay_within_the_limits_and_refusals_are_real(
        p in params(),
        limits in limits(),
        from_fraction in 0.0..=1.0f64,
    ) {
        let path = match p.trajectory.build(&p) {
            Ok(path) => path,
            Err(_) => return Ok(()), // invalid, or beyond the excitation's own caps
        };
        let length_s = match p.trajectory {
            TrajectorySpec::Sine => 1.0 / p.sine_frequency_hz,
            TrajectorySpec::Gait => p.gait_period_s,
            _ => path.nominal_duration_s(),
        };
        let (lo, hi, v, a) = sampled(path.as_ref(), &grid(0.0, length_s, 200_000));
        let (band_lo, band_hi) = (limits.angle_min_rad, limits.angle_max_rad);
        let from_inside = band_lo + from_fraction * (band_hi - band_lo);
        let blend_times = grid(0.0, p.blend_s, 20_000);
        let mut blend_v = 0.0_f64;
        let mut blend_a = 0.0_f64;
        let checked = p.trajectory.build_checked(&p, &limits);
        for from in [band_lo, band_hi, from_inside] {
            let blend = Blend::new(from, p.blend_s, p.trajectory.build(&p).unwrap()).unwrap();
            let (b_lo, b_hi, bv, ba) = sampled(&blend, &blend_times);
            blend_v = blend_v.max(bv);
            blend_a = blend_a.max(ba);
            if checked.is_ok() {
                prop_assert!(within(band_lo, b_lo) && within(b_hi, band_hi),
                    "blend from {from}: {b_lo}..{b_hi} outside {band_lo}..{band_hi}");
            }
        }
        match checked {
            Ok(_) => {
                prop_assert!(within(band_lo, lo) && within(hi, band_hi),
                    "{lo}..{hi} outside {band_lo}..{band_hi}");
                prop_assert!(within(v, limits.velocity_max_rad_s), "speed {v}");
                prop_assert!(within(a, limits.acceleration_max_rad_s2), "acceleration {a}");
                prop_assert!(within(blend_v, limits.velocity_max_rad_s), "blend {blend_v}");
                prop_assert!(within(blend_a, limits.acceleration_max_rad_s2),
                    "blend {blend_a}");
            }
            Err(TrajectoryError::BeyondLimits(b)) => {
                let reached = match (b.key, b.limit) {
                    (_, PathLimit::AngleMin) => -lo,
                    (_, PathLimit::AngleMax) => hi,
                    ("blend_s", PathLimit::Velocity) => blend_v,
                    ("blend_s", PathLimit::Acceleration) => blend_a,
                    (_, PathLimit::Velocity) => v,
                    (_, PathLimit::Acceleration) => a,
                };
                let demand = if b.limit == PathLimit::AngleMin { -b.demand } else { b.demand };
                prop_assert!(reached >= demand - 1e-3 * demand.abs() - 1e-9,
                    "{b}: sampling reaches {reached}");
            }
            Err(e) => prop_assert!(false, "{e}"),
        }
    }
}
