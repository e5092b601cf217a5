//! The robust SMC-SP's online estimates as a rig sees them: they find the plant, freeze
//! during a hold, and call a broken valve implausible instead of adapting to it.

use ehs_control::{
    Controller, ControllerParams, Estimates, Implausible, Measurement, RefSample, build,
};
use ehs_model::{FractionalDeadTime, Plant, PlantParams};

/// How the simulated valve misbehaves.
#[derive(Clone, Copy, PartialEq)]
enum Valve {
    Healthy,
    /// The flow acts with the opposite sign from `t` on.
    ReversedAfter(f64),
    /// The spool holds the current it had at `t`.
    StuckAfter(f64),
}

/// Runs the default controller (nominal model, 0.1 s) on `truth` for `seconds`: a sine
/// until `hold_after`, then a hold. Returns the estimates at every second.
fn run(truth: &PlantParams, valve: Valve, seconds: f64, hold_after: f64) -> Vec<Estimates> {
    run_on(
        &mut *default_controller(),
        truth,
        valve,
        seconds,
        hold_after,
    )
}

/// The default controller for the nominal model at 0.1 s.
fn default_controller() -> Box<dyn Controller> {
    let model = PlantParams {
        dead_time_s: 0.1,
        ..PlantParams::default()
    };
    build(&ControllerParams::default(), &model)
}

/// [`run`] on a given controller (started afresh from rest at 0 rad).
fn run_on(
    controller: &mut dyn Controller,
    truth: &PlantParams,
    valve: Valve,
    seconds: f64,
    hold_after: f64,
) -> Vec<Estimates> {
    let mut plant = Plant::new(truth);
    let mut delay = FractionalDeadTime::new(truth.dead_time_s, 1e-3, plant.state());
    controller.reset(&Measurement::default());
    let (mut applied, mut stuck) = (0.0, None);
    let mut out = Vec::new();
    for k in 0..(seconds * 1e3) as usize {
        let t = k as f64 * 1e-3;
        let seen = delay.push(plant.state());
        let y = Measurement {
            theta_rad: seen.theta_rad,
            pl_pa: Some(seen.pl_pa),
            applied_current_a: applied,
        };
        let a = if t < hold_after { 0.3 } else { 0.0 };
        let w = std::f64::consts::TAU;
        let r = RefSample {
            pos_rad: a * (w * t).sin(),
            vel_rad_s: a * w * (w * t).cos(),
            acc_rad_s2: -a * w * w * (w * t).sin(),
            jerk_rad_s3: -a * w * w * w * (w * t).cos(),
        };
        let u = controller.step(&y, &r);
        applied = plant.coeffs().saturate_current(u);
        let at_valve = match valve {
            Valve::ReversedAfter(t0) if t >= t0 => -applied,
            Valve::StuckAfter(t0) if t >= t0 => *stuck.get_or_insert(applied),
            _ => applied,
        };
        plant.advance(at_valve, 0.0, 1e-3);
        if k % 1000 == 999 {
            out.push(controller.estimates());
        }
    }
    out
}

fn nominal_at(dead_time_s: f64) -> PlantParams {
    PlantParams {
        dead_time_s,
        ..PlantParams::default()
    }
}

#[test]
fn the_estimates_find_a_rig_that_is_not_the_model() {
    let truth = PlantParams {
        Kv: 0.8 * PlantParams::default().Kv,
        J: 1.2,
        B: 6.0,
        gravity_torque: 20.0,
        ..nominal_at(0.106)
    };
    let e = *run(&truth, Valve::Healthy, 6.0, 99.0).last().unwrap();
    assert!((e.dead_time_s - 0.106).abs() < 1.5e-3, "{e:?}");
    let effective_gain = e.flow_gain_ratio * (e.supply_pa / 10.0e6).sqrt();
    assert!((effective_gain - 0.8).abs() < 0.02, "{e:?}");
    assert!((e.inertia_kg_m2 - 1.2).abs() < 0.02, "{e:?}");
    assert!((e.damping_nm_s_rad - 6.0).abs() < 0.2, "{e:?}");
    assert!((e.gravity_torque_nm - 20.0).abs() < 0.5, "{e:?}");
    assert_eq!(e.implausible, None);
}

#[test]
fn a_long_hold_freezes_the_estimates() {
    let truth = PlantParams {
        Kv: 0.85 * PlantParams::default().Kv,
        J: 1.15,
        ..nominal_at(0.103)
    };
    let all = run(&truth, Valve::Healthy, 30.0, 5.0);
    // From a second into the hold (the windows have emptied) to its end, 24 s later.
    let (start, end) = (all[6], all[29]);
    for (a, b, what) in [
        (start.flow_gain_ratio, end.flow_gain_ratio, "flow gain"),
        (start.inertia_kg_m2, end.inertia_kg_m2, "inertia"),
        (start.damping_nm_s_rad, end.damping_nm_s_rad, "damping"),
        (start.dead_time_s, end.dead_time_s, "dead time"),
    ] {
        assert!(
            ((a - b) / a).abs() < 1e-3,
            "{what} drifted in the hold: {a} -> {b}"
        );
    }
}

#[test]
fn a_reversed_valve_is_implausible_not_adapted_to() {
    let all = run(&nominal_at(0.1), Valve::ReversedAfter(3.0), 6.0, 99.0);
    assert_eq!(all[2].implausible, None, "healthy before: {:?}", all[2]);
    let after = all.last().unwrap();
    assert!(
        matches!(after.implausible, Some(Implausible::FlowGain(g)) if g < 0.5),
        "{after:?}"
    );
    let kept = after.flow_gain_ratio * (after.supply_pa / 10.0e6).sqrt();
    assert!(
        kept > 0.5,
        "the model keeps the last plausible flow: {after:?}"
    );
}

#[test]
fn a_stuck_valve_is_implausible_not_adapted_to() {
    let all = run(&nominal_at(0.1), Valve::StuckAfter(3.0), 6.0, 99.0);
    assert_eq!(all[2].implausible, None);
    assert!(
        all[3..].iter().any(|e| e.implausible.is_some()),
        "{:?}",
        all.last()
    );
}

#[test]
fn a_start_after_an_implausible_estimate_learns_again_from_the_configured_model() {
    let mut controller = default_controller();
    let broken = run_on(
        &mut *controller,
        &nominal_at(0.1),
        Valve::ReversedAfter(3.0),
        6.0,
        99.0,
    );
    assert!(broken.last().unwrap().implausible.is_some());
    // The valve repaired, the fault reset and the joint started again: no fault on the
    // rejected estimate, the model as configured, then the plant learnt again.
    let again = run_on(
        &mut *controller,
        &nominal_at(0.1),
        Valve::Healthy,
        4.0,
        99.0,
    );
    assert!(again.iter().all(|e| e.implausible.is_none()), "{again:?}");
    let e = again.last().unwrap();
    assert!((e.flow_gain_ratio - 1.0).abs() < 0.05, "{e:?}");
    assert!((e.dead_time_s - 0.1).abs() < 1.5e-3, "{e:?}");
}
