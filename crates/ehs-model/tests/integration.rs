//! Integration accuracy and physical properties of the plant model.

use ehs_model::{Plant, PlantParams, PlantState, StateVector};
use proptest::prelude::*;

/// Integrates 0.3 s of a tick-wise held, varying current with substep `h`.
fn run(h: f64) -> StateVector {
    let params = PlantParams::default();
    let d = params.derived();
    let mut x = StateVector::new(0.1, 0.0, 0.0, 0.0);
    let substeps = (1e-3 / h).round() as usize;
    for k in 0..300 {
        let t = k as f64 * 1e-3;
        let u = 0.006 * (2.0 * std::f64::consts::PI * 3.0 * t).sin();
        for _ in 0..substeps {
            x = d.rk4_step(&x, u, 0.0, h);
        }
    }
    x
}

fn scaled_error(a: &StateVector, b: &StateVector) -> f64 {
    // Normalise each state by a typical magnitude: 1 rad, 1 rad/s, 1 MPa.
    let s = [1.0, 1.0, 1.0e6, 1.0];
    (0..3)
        .map(|i| ((a[i] - b[i]) / s[i]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn rk4_error_shrinks_sixteenfold_when_the_step_halves() {
    let reference = run(1e-3 / 64.0);
    let e1 = scaled_error(&run(1e-3 / 2.0), &reference);
    let e2 = scaled_error(&run(1e-3 / 4.0), &reference);
    let e3 = scaled_error(&run(1e-3 / 8.0), &reference);
    let r1 = e1 / e2;
    let r2 = e2 / e3;
    assert!(e1 > 1e-9, "errors too small to measure an order: {e1}");
    assert!((12.0..20.0).contains(&r1), "ratio {r1} (e1 {e1}, e2 {e2})");
    assert!((12.0..20.0).contains(&r2), "ratio {r2} (e2 {e2}, e3 {e3})");
}

#[test]
fn default_substep_is_accurate_against_full_opening_and_near_max_torque() {
    // Full opening against 0.98 of the maximum torque (plant-nominal.toml's hard case).
    let base = PlantParams {
        gravity_torque: 0.0,
        ..PlantParams::default()
    };
    let torque = 0.98 * base.derived().max_torque_nm();
    let mut coarse = Plant::new(&base);
    let mut fine = Plant::new(&PlantParams {
        rk4_step_s: 1e-6,
        ..base.clone()
    });
    for _ in 0..500 {
        coarse.advance(base.rated_current, torque, 1e-3);
        fine.advance(base.rated_current, torque, 1e-3);
    }
    let (c, f) = (coarse.state(), fine.state());
    assert!((c.theta_rad - f.theta_rad).abs() < 1e-7, "{c:?} {f:?}");
    assert!((c.pl_pa - f.pl_pa).abs() < 10.0, "{c:?} {f:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Whatever bounded current sequence drives it, the integration stays finite and
    /// bounded: the speed stays below the no-load speed (plus the gravity-driven part) and
    /// the load pressure below a few times the supply (a closing valve on a moving mass
    /// legitimately compresses the oil beyond Ps; the model has no cavitation).
    #[test]
    fn state_stays_bounded(currents in prop::collection::vec(-0.01f64..0.01, 50..200),
                                    theta0 in -1.0f64..1.0) {
        let params = PlantParams::default();
        let no_load = params.derived().no_load_speed_rad_s(params.rated_current);
        let mut p = Plant::new(&params);
        p.set_state(PlantState { theta_rad: theta0, ..PlantState::default() });
        for &u in &currents {
            p.advance(u, 0.0, 1e-3);
            let s = p.state();
            prop_assert!(s.is_finite());
            prop_assert!(s.pl_pa.abs() <= 3.0 * params.Ps, "{:?}", s);
            prop_assert!(s.omega_rad_s.abs() <= 1.5 * no_load, "{:?}", s);
        }
    }

    /// With zero current and no gravity, the valve is closed: speed decays and the angle
    /// moves no further than the initial speed allows.
    #[test]
    fn closed_valve_dissipates(omega0 in -3.0f64..3.0) {
        let params = PlantParams { gravity_torque: 0.0, ..PlantParams::default() };
        let mut p = Plant::new(&params);
        p.set_state(PlantState { omega_rad_s: omega0, ..PlantState::default() });
        for _ in 0..3000 {
            p.advance(0.0, 0.0, 1e-3);
        }
        let s = p.state();
        prop_assert!(s.omega_rad_s.abs() < 1e-3 * omega0.abs().max(1e-3));
        prop_assert!(s.theta_rad.abs() <= omega0.abs() * 0.2);
    }
}
