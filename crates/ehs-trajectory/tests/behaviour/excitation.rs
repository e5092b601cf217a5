//! The identification excitation: bounds, smoothness, spectrum and what it excites in the
//! nominal plant.

use ehs_model::PlantParams;
use ehs_trajectory::{
    EXCITATION_ACCELERATION_MAX_RAD_S2, EXCITATION_VELOCITY_MAX_RAD_S, Excitation,
    ExcitationSettings, RefSample, ReferenceParams, Trajectory, TrajectorySpec,
};
use nalgebra::{DMatrix, DVector, Matrix4, SymmetricEigen};

use crate::common::{H, assert_continuous_to_jerk, assert_derivatives_match, grid};

/// The default soft band of `[limits]`, deg.
const SOFT_BAND_DEG: (f64, f64) = (-20.0, 45.0);

fn default_settings() -> ExcitationSettings {
    ReferenceParams::default().excitation_settings()
}

fn default_excitation() -> Excitation {
    Excitation::new(&default_settings()).unwrap()
}

/// Samples every millisecond from `start_s` to `end_s`.
fn samples(traj: &dyn Trajectory, start_s: f64, end_s: f64) -> Vec<RefSample> {
    let n = ((end_s - start_s) * 1000.0).round() as usize;
    grid(start_s, end_s, n)
        .into_iter()
        .map(|t| traj.sample(t))
        .collect()
}

#[test]
fn defaults_stay_in_the_soft_band_with_margin_at_speeds_the_valve_can_follow() {
    let e = default_excitation();
    let s = default_settings();
    let all = samples(&e, 0.0, e.nominal_duration_s());
    let lo = all.iter().map(|r| r.pos_rad).fold(f64::INFINITY, f64::min);
    let hi = all
        .iter()
        .map(|r| r.pos_rad)
        .fold(f64::NEG_INFINITY, f64::max);
    let speed = all.iter().map(|r| r.vel_rad_s.abs()).fold(0.0, f64::max);
    let acc = all.iter().map(|r| r.acc_rad_s2.abs()).fold(0.0, f64::max);
    // The multi-sine's largest deviation is exactly the amplitude.
    let deviation = (s.center_rad - lo).max(hi - s.center_rad);
    assert!((deviation - s.amplitude_rad).abs() < 1e-5, "{deviation}");
    // At least 5 deg inside either default soft limit.
    assert!(
        lo.to_degrees() >= SOFT_BAND_DEG.0 + 5.0,
        "{}",
        lo.to_degrees()
    );
    assert!(
        hi.to_degrees() <= SOFT_BAND_DEG.1 - 5.0,
        "{}",
        hi.to_degrees()
    );
    // Well under half the no-load speed (5.86 rad/s), moderate acceleration.
    assert!(speed <= EXCITATION_VELOCITY_MAX_RAD_S, "{speed} rad/s");
    assert!(acc <= EXCITATION_ACCELERATION_MAX_RAD_S2, "{acc} rad/s^2");
    // It uses a good part of that room: large swings, not a timid wiggle.
    assert!(speed > 1.5 && acc > 30.0, "{speed} rad/s, {acc} rad/s^2");
    // The peaks found at construction are the peaks of the path.
    let p = e.peaks();
    assert!((p.velocity_rad_s - speed).abs() < 1e-3 && (p.acceleration_rad_s2 - acc).abs() < 0.05);
    assert!((p.angle_min_rad - lo).abs() < 1e-6 && (p.angle_max_rad - hi).abs() < 1e-6);
}

#[test]
fn fades_in_from_rest_at_the_centre_and_back_to_rest() {
    let e = default_excitation();
    let s = default_settings();
    assert_eq!(e.sample(0.0), RefSample::at_rest(s.center_rad));
    assert_eq!(e.sample(-1.0), RefSample::at_rest(s.center_rad));
    assert_eq!(e.nominal_duration_s(), s.duration_s);
    assert_eq!(e.sample(s.duration_s), RefSample::at_rest(s.center_rad));
    assert_eq!(e.sample(1e9), RefSample::at_rest(s.center_rad));
    for t in [s.fade_s, s.duration_s - s.fade_s, s.duration_s] {
        assert_continuous_to_jerk(&e, t, (t - 1.0, t + 1.0));
    }
    // It moves shortly after the start: the fade does not wait.
    assert!((e.sample(0.5).pos_rad - s.center_rad).abs() > 1e-4);
}

#[test]
fn derivatives_match_finite_differences() {
    let e = default_excitation();
    let s = default_settings();
    let mut times = grid(H, s.duration_s + 0.5, 20_000);
    for edge in [s.fade_s, s.duration_s - s.fade_s, s.duration_s] {
        times.extend([edge - H / 2.0, edge, edge + H / 2.0]);
    }
    assert_derivatives_match(&e, &times, 1e-4);
}

#[test]
fn is_deterministic_and_periodic_between_the_fades() {
    let (a, b) = (default_excitation(), default_excitation());
    assert_eq!(a, b);
    let period_s = 1.0 / default_settings().min_frequency_hz;
    for t in grid(2.0, 7.0, 500) {
        assert_eq!(a.sample(t), b.sample(t));
        let later = a.sample(t + 5.0 * period_s);
        assert!(
            (later.pos_rad - a.sample(t).pos_rad).abs() < 1e-9,
            "t = {t}"
        );
    }
}

#[test]
fn its_lines_span_the_band_log_spaced() {
    let f: Vec<f64> = default_excitation().frequencies_hz().collect();
    assert!(
        (f[0] - 0.2).abs() < 1e-12 && (f[f.len() - 1] - 6.0).abs() < 1e-9,
        "{f:?}"
    );
    assert!(f.len() >= 10, "{f:?}");
    // At most an octave between neighbours: no part of the band left empty.
    for pair in f.windows(2) {
        assert!(pair[1] > pair[0] && pair[1] / pair[0] <= 2.0, "{f:?}");
    }
}

/// Columns scaled to unit norm: the condition number then measures collinearity only.
fn condition_number(rows: &[[f64; 4]]) -> f64 {
    let mut gram = Matrix4::<f64>::zeros();
    for r in rows {
        for i in 0..4 {
            for j in 0..4 {
                gram[(i, j)] += r[i] * r[j];
            }
        }
    }
    let d: Vec<f64> = (0..4).map(|i| gram[(i, i)].sqrt()).collect();
    let normalised = Matrix4::from_fn(|i, j| gram[(i, j)] / (d[i] * d[j]));
    let eig = SymmetricEigen::new(normalised).eigenvalues;
    (eig.max() / eig.min()).sqrt()
}

#[test]
fn inertia_damping_gravity_and_an_offset_are_separable() {
    let e = default_excitation();
    let s = default_settings();
    let rows: Vec<[f64; 4]> = samples(&e, s.fade_s, s.duration_s - s.fade_s)
        .iter()
        .map(|r| [r.acc_rad_s2, r.vel_rad_s, r.pos_rad.sin(), 1.0])
        .collect();
    let kappa = condition_number(&rows);
    assert!(kappa < 5.0, "condition number {kappa}");
    // A single sine, for contrast, cannot separate inertia from gravity.
    let sine = ehs_trajectory::Sine::new(s.center_rad, s.amplitude_rad, 1.0).unwrap();
    let sine_rows: Vec<[f64; 4]> = samples(&sine, 0.0, 40.0)
        .iter()
        .map(|r| [r.acc_rad_s2, r.vel_rad_s, r.pos_rad.sin(), 1.0])
        .collect();
    assert!(condition_number(&sine_rows) > 10.0 * kappa);
}

#[test]
fn least_squares_on_the_ideal_response_recovers_the_nominal_mechanics() {
    let d = PlantParams::default().derived();
    let e = default_excitation();
    let s = default_settings();
    let refs = samples(&e, s.fade_s, s.duration_s - s.fade_s);
    // Torque A1*R*P_L the ideal response needs, with 1 N m of deterministic noise.
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    let mut noise = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let x = DMatrix::from_fn(refs.len(), 3, |i, j| {
        let r = &refs[i];
        [r.acc_rad_s2, r.vel_rad_s, r.pos_rad.sin()][j]
    });
    let y = DVector::from_fn(refs.len(), |i, _| {
        let r = &refs[i];
        d.j * r.acc_rad_s2 + d.b * r.vel_rad_s + d.gravity_torque * r.pos_rad.sin() + noise()
    });
    let theta = (x.transpose() * &x)
        .lu()
        .solve(&(x.transpose() * y))
        .unwrap();
    for (got, want, name) in [
        (theta[0], d.j, "J"),
        (theta[1], d.b, "B"),
        (theta[2], d.gravity_torque, "gravity_torque"),
    ] {
        assert!((got - want).abs() < 0.01 * want, "{name}: {got} vs {want}");
    }
}

#[test]
fn the_valve_works_in_all_four_quadrants_within_its_rating() {
    let p = PlantParams::default();
    let d = p.derived();
    let e = default_excitation();
    let s = default_settings();
    let refs = samples(&e, s.fade_s, s.duration_s - s.fade_s);
    let mut quadrants = [0usize; 4];
    let (mut pl_min, mut pl_max, mut u_peak) = (0.0_f64, 0.0_f64, 0.0_f64);
    for r in &refs {
        let (sn, cs) = r.pos_rad.sin_cos();
        let torque = d.j * r.acc_rad_s2 + d.b * r.vel_rad_s + d.gravity_torque * sn;
        let torque_dot =
            d.j * r.jerk_rad_s3 + d.b * r.acc_rad_s2 + d.gravity_torque * cs * r.vel_rad_s;
        let (pl, pl_dot) = (torque / d.a1r, torque_dot / d.a1r);
        let flow = d.a1r * r.vel_rad_s + d.ctp * pl + pl_dot / d.kh;
        let dp = if flow >= 0.0 { d.ps - pl } else { d.ps + pl };
        let current = flow / (d.flow_gain * dp.sqrt());
        quadrants[usize::from(flow < 0.0) * 2 + usize::from(pl < 0.0)] += 1;
        (pl_min, pl_max) = (pl_min.min(pl), pl_max.max(pl));
        u_peak = u_peak.max(current.abs());
    }
    // Both flow directions against both signs of load pressure, each a tenth of the time.
    for (q, &n) in quadrants.iter().enumerate() {
        assert!(n * 10 >= refs.len(), "quadrant {q}: {quadrants:?}");
    }
    // A range of load pressures, several MPa either way, far from the supply pressure.
    assert!(pl_min < -2e6 && pl_max > 2e6, "{pl_min}..{pl_max} Pa");
    assert!(
        pl_min > -0.6 * d.ps && pl_max < 0.6 * d.ps,
        "{pl_min}..{pl_max} Pa"
    );
    // The valve can follow it: at most 60 % of its rated current.
    assert!(u_peak < 0.6 * p.rated_current, "{u_peak} A");
}

#[test]
fn faster_or_wider_settings_are_refused_with_the_reason() {
    type Edit = fn(&mut ExcitationSettings);
    let cases: [(Edit, &str, &str); 8] = [
        (|s| s.amplitude_rad = 0.0, "amplitude_rad", "must be > 0"),
        (
            |s| s.amplitude_rad = 0.7,
            "amplitude_rad",
            "needs a peak speed of",
        ),
        (
            |s| s.center_rad = 1.9,
            "amplitude_rad",
            "exceeds the 120 deg limit",
        ),
        (
            |s| s.max_frequency_hz = 12.0,
            "amplitude_rad",
            "needs a peak",
        ),
        (
            |s| s.max_frequency_hz = 25.0,
            "max_frequency_hz",
            "must be <= 20",
        ),
        (
            |s| s.min_frequency_hz = 0.01,
            "min_frequency_hz",
            "must be >= 0.05",
        ),
        (|s| s.duration_s = 8.0, "duration_s", "must be >= 9"),
        (|s| s.fade_s = f64::NAN, "fade_s", "must be finite"),
    ];
    for (edit, key, reason) in cases {
        let mut s = default_settings();
        edit(&mut s);
        let err = Excitation::new(&s).unwrap_err();
        assert_eq!(err.key, key, "{err}");
        assert!(err.reason.contains(reason), "{err}");
    }
}

#[test]
fn is_selected_by_name_and_configured_in_degrees() {
    let p: ReferenceParams = toml::from_str::<toml::Table>(
        "trajectory = \"excitation\"\nexcitation_center_deg = 10.0\nexcitation_amplitude_deg = 15.0\n",
    )
    .unwrap()
    .try_into()
    .unwrap();
    assert_eq!(p.trajectory, TrajectorySpec::Excitation);
    assert_eq!(p.trajectory.to_string(), "excitation");
    let built = p.trajectory.build(&p).unwrap();
    let direct = Excitation::new(&ExcitationSettings {
        center_rad: 10f64.to_radians(),
        amplitude_rad: 15f64.to_radians(),
        ..default_settings()
    })
    .unwrap();
    for t in grid(0.0, 50.0, 997) {
        assert_eq!(built.sample(t), direct.sample(t));
    }
    let too_fast = ReferenceParams {
        excitation_amplitude_deg: 40.0,
        ..ReferenceParams::default()
    };
    // The demand is measured when the excitation is selected.
    assert!(too_fast.validate().is_ok());
    let too_fast = ReferenceParams {
        trajectory: TrajectorySpec::Excitation,
        ..too_fast
    };
    let err = too_fast.validate().unwrap_err();
    assert_eq!(err.key, "excitation_amplitude_deg", "{err}");
    assert!(err.reason.contains("rad/s"), "{err}");
}
