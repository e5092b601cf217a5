//! The daemon on a plant that is not its model, on simulated time (the real loop and
//! `config/sim.toml`, as `ehsd --config` runs them): the shipped mismatched plant file
//! tracks the gait without a trip and is identified online; reversed and stuck valves
//! trip within a bounded time and are never adapted to; a long hold freezes the
//! estimates; the dead-time warning is raised outside its band, not inside.

mod rig;

use std::sync::Arc;
use std::time::Duration;

use ehs_config::Config;
use ehs_loop::core::SharedTrajectory;
use ehs_loop::telemetry::{CycleRecord, StateCode};
use ehs_node::valve_fault::ValveFaults;
use ehs_protocol::ValveMode;
use ehs_trajectory::{RefSample, Trajectory};
use ehsd::estimate_watch::{DeadTimeWatch, Warning};
use rig::scenario::{self, config_file, first_trip, rmse_deg, sim_config};
use rig::stepped::Outcome;

/// The mismatched plant of `config/sim-mismatched-plant.toml`, the controller nominal.
fn mismatched() -> Config {
    sim_config(Some(&config_file("sim-mismatched-plant.toml")))
}

/// `config`'s gait for `seconds`.
fn gait(config: &Config, seconds: f64) -> Outcome {
    scenario::run(config, scenario::trajectory(config), seconds)
}

/// The mismatched joint with `faults` injected, on the gait for 6 s.
fn with_valve_faults(faults: ValveFaults) -> Outcome {
    let mut config = mismatched();
    config.sim.reversed_valve_after_s = faults.reversed_after.map(|d| d.as_secs_f64());
    config.sim.stuck_valve_after_s = faults.stuck_after.map(|d| d.as_secs_f64());
    gait(&config, 6.0)
}

#[test]
fn the_mismatched_plant_tracks_the_gait_for_10_s_without_a_trip_and_is_identified() {
    let config = mismatched();
    let run = gait(&config, 11.5);
    let running: Vec<&CycleRecord> = run
        .records
        .iter()
        .filter(|r| r.state == StateCode::Running)
        .collect();
    assert!(running.len() >= 10_000, "{} periods running", running.len());
    let last = run.records.last().expect("records");
    assert_eq!(last.state, StateCode::Running, "{last:?}");
    assert!(run.records.iter().all(|r| r.fault_code == 0));
    // The same window as the daemon's summary: after the blend and a second.
    let rmse = rmse_deg(&run.records, running[0].t_s + 1.0);
    assert!(rmse < 0.1, "rmse {rmse} deg");
    let divergence = running
        .iter()
        .map(|r| r.divergence_rad.abs().to_degrees())
        .fold(0.0, f64::max);
    assert!(
        divergence < 0.5 * config.safety.divergence_max_deg,
        "divergence {divergence} deg"
    );
    // The online estimates found the joint (Kv x0.8, Ps x1.1, J x1.2, B x0.8, 0.107 s).
    let e = last.estimates;
    assert!((e.dead_time_s - 0.107).abs() < 1e-9, "{e:?}");
    assert!((e.flow_gain_ratio - 0.8).abs() < 0.04, "{e:?}");
    assert!((e.supply_pa / 11.0e6 - 1.0).abs() < 0.05, "{e:?}");
    assert!((e.inertia_kg_m2 - 1.2).abs() < 0.03, "{e:?}");
    assert!((e.damping_nm_s_rad - 4.0).abs() < 0.2, "{e:?}");
    assert!(!e.dead_time_at_limit && e.implausible.is_none(), "{e:?}");
}

/// Checks that `run` tripped within `bound_s` of `onset_s` by one of `faults` and then
/// kept the valve off: the trip (state, code), and how long after the onset.
fn tripped(run: &Outcome, onset_s: f64, bound_s: f64, faults: &[u16]) -> (CycleRecord, f64) {
    let trip = *first_trip(&run.records).expect("never tripped");
    let after_s = trip.t_s - onset_s;
    assert!(
        (0.0..=bound_s).contains(&after_s),
        "tripped {after_s} s after the onset: {trip:?}"
    );
    assert!(
        matches!(trip.state, StateCode::Stopping | StateCode::Faulted),
        "{trip:?}"
    );
    let last = run.records.last().expect("records");
    assert_eq!(last.state, StateCode::Faulted, "latched: {last:?}");
    assert!(faults.contains(&last.fault_code), "{last:?}");
    // After the category-1 ramp at the most, nothing energises the valve again.
    let off_from_ns = ((trip.t_s + 0.03) * 1e9) as u64;
    let late = run.commands.iter().filter(|c| c.t_ns >= off_from_ns);
    for c in late {
        assert!(c.mode != ValveMode::Active && c.current_a == 0.0, "{c:?}");
    }
    (*last, after_s)
}

/// Onsets across a gait cycle (1 s), s.
const ONSETS_S: [f64; 4] = [3.0, 3.2, 3.65, 3.95];
/// The bound on detection: the dead time plus a few hundred milliseconds, s.
const TRIP_WITHIN_S: f64 = 0.5;

#[test]
fn a_reversed_valve_trips_within_half_a_second_and_is_never_adapted_to() {
    for onset_s in ONSETS_S {
        let run = with_valve_faults(ValveFaults {
            reversed_after: Some(Duration::from_secs_f64(onset_s)),
            stuck_after: None,
        });
        // Divergence, an implausible estimate or a pressure or torque limit, whichever is
        // first.
        let (last, after_s) = tripped(&run, onset_s, TRIP_WITHIN_S, &[202, 204, 303, 304]);
        println!(
            "reversed at {onset_s} s: E{} after {after_s:.3} s",
            last.fault_code
        );
    }
}

/// The joint with the valve reversed (or stuck) at `onset_s`: the trip's fault must be
/// `code`, category 0 (straight to faulted, no ramp) for an implausible estimate.
fn trips_by(reversed: bool, onset_s: f64, code: u16) -> CycleRecord {
    let onset = Some(Duration::from_secs_f64(onset_s));
    let run = with_valve_faults(ValveFaults {
        reversed_after: onset.filter(|_| reversed),
        stuck_after: onset.filter(|_| !reversed),
    });
    let (last, after_s) = tripped(&run, onset_s, TRIP_WITHIN_S, &[code]);
    let trip = first_trip(&run.records).expect("trip");
    let category_0 = code == 204;
    assert_eq!(trip.state == StateCode::Faulted, category_0, "{trip:?}");
    assert!(last.fault_value.is_finite(), "{last:?}");
    let which = last.estimates.implausible;
    assert_eq!(which.is_some(), category_0, "{last:?}");
    println!(
        "{} at {onset_s} s: E{code} after {after_s:.3} s, value {:.4}{}",
        if reversed { "reversed" } else { "stuck" },
        last.fault_value,
        which.map_or(String::new(), |i| format!(" ({i})"))
    );
    last
}

#[test]
fn a_reversed_valve_in_mid_stride_is_an_implausible_estimate_and_a_category_0_stop() {
    trips_by(true, 3.0, 204);
}

#[test]
fn a_stuck_valve_in_mid_stride_is_an_implausible_estimate_and_a_category_0_stop() {
    trips_by(false, 3.0, 204);
}

#[test]
fn a_valve_stuck_at_another_phase_trips_on_the_predictors_divergence_first() {
    let last = trips_by(false, 3.65, 202);
    assert!(last.fault_value.abs() > 5f64.to_radians(), "{last:?}");
}

#[test]
fn a_stuck_valve_trips_within_half_a_second() {
    for onset_s in ONSETS_S {
        let run = with_valve_faults(ValveFaults {
            reversed_after: None,
            stuck_after: Some(Duration::from_secs_f64(onset_s)),
        });
        let (last, after_s) = tripped(&run, onset_s, TRIP_WITHIN_S, &[202, 204, 203, 304]);
        println!(
            "stuck at {onset_s} s: E{} after {after_s:.3} s",
            last.fault_code
        );
    }
}

/// The configured gait until `until_s`, then held still where it was.
struct GaitThenHold {
    gait: SharedTrajectory,
    until_s: f64,
}

impl Trajectory for GaitThenHold {
    fn sample(&self, t_s: f64) -> RefSample {
        if t_s < self.until_s {
            self.gait.sample(t_s)
        } else {
            RefSample::at_rest(self.gait.sample(self.until_s).pos_rad)
        }
    }

    fn nominal_duration_s(&self) -> f64 {
        f64::INFINITY
    }
}

#[test]
fn a_long_hold_freezes_the_estimates() {
    let config = mismatched();
    let gait = scenario::trajectory(&config);
    // Hold where the gait turns (speed near zero), after 5 s of learning.
    let until_s = (5000..6000)
        .map(|ms| f64::from(ms) * 1e-3)
        .min_by(|a, b| {
            let speed = |t: f64| gait.sample(t).vel_rad_s.abs();
            speed(*a).total_cmp(&speed(*b))
        })
        .expect("a turn");
    let hold = SharedTrajectory(Arc::new(GaitThenHold { gait, until_s }));
    let run = scenario::run(&config, hold, until_s + 21.5);
    let last = run.records.last().expect("records");
    assert_eq!(last.state, StateCode::Running, "{last:?}");
    // From 1.5 s into the hold (the delayed measurement has settled) to its end, 20 s.
    let start = run
        .records
        .iter()
        .find(|r| r.state == StateCode::Running)
        .expect("running")
        .t_s;
    let settled = run
        .records
        .iter()
        .find(|r| r.t_s >= start + until_s + 1.5)
        .expect("hold");
    let (a, b) = (settled.estimates, last.estimates);
    // They had learnt something (not the nominal 1.0 / 10 MPa / 1 kg m^2)...
    assert!(a.flow_gain_ratio < 0.9 && a.inertia_kg_m2 > 1.1, "{a:?}");
    // ...and nothing of it moves while the joint stands still.
    let frozen = |x: f64, y: f64| x == y;
    assert!(frozen(a.dead_time_s, b.dead_time_s), "{a:?} -> {b:?}");
    assert!(
        frozen(a.flow_gain_ratio, b.flow_gain_ratio),
        "{a:?} -> {b:?}"
    );
    assert!(frozen(a.supply_pa, b.supply_pa), "{a:?} -> {b:?}");
    assert!(frozen(a.inertia_kg_m2, b.inertia_kg_m2), "{a:?} -> {b:?}");
    assert!(
        frozen(a.damping_nm_s_rad, b.damping_nm_s_rad),
        "{a:?} -> {b:?}"
    );
    assert!(
        frozen(a.gravity_torque_nm, b.gravity_torque_nm),
        "{a:?} -> {b:?}"
    );
    // As `ehsctl status` shows them (the push observer aside: it tracks disturbances).
    let shown = |e: &ehs_loop::estimates::Estimates| ehs_loop::estimates::Estimates {
        external_torque_nm: 0.0,
        ..*e
    };
    assert_eq!(shown(&a), shown(&b));
    let push = run
        .records
        .iter()
        .filter(|r| r.t_s >= settled.t_s)
        .map(|r| r.estimates.external_torque_nm.abs())
        .fold(0.0, f64::max);
    assert!(push < 0.5, "the push estimate drifted to {push} N m");
}

/// The warnings a run's records raise, as the supervisor watches them.
fn warnings_raised(config: &Config, run: &Outcome) -> Vec<Warning> {
    let mut watch = DeadTimeWatch::default();
    let (nominal, band) = (config.plant.dead_time_s, config.safety.dead_time_band_s);
    run.records
        .iter()
        .flat_map(|r| watch.update(r, nominal, band))
        .filter(|c| c.began)
        .map(|c| c.warning)
        .collect()
}

#[test]
fn the_dead_time_warning_is_raised_outside_its_band_and_not_inside() {
    let mut config = mismatched();
    assert_eq!(config.safety.dead_time_band_s, 0.010);
    // 0.107 s (the shipped file): inside the band, no warning.
    let inside = gait(&config, 6.0);
    assert!(warnings_raised(&config, &inside).is_empty());
    // 0.111 s: outside the band, inside the search span; once, not every period.
    let joint = config.sim.plant.as_mut().expect("plant file");
    joint.dead_time_s = 0.111;
    let outside = gait(&config, 6.0);
    assert_eq!(
        warnings_raised(&config, &outside),
        [Warning::DeadTimeOutsideBand]
    );
    // 0.116 s: beyond the search span too (the estimate stops at its end, 0.112 s).
    config.sim.plant.as_mut().expect("plant file").dead_time_s = 0.116;
    let beyond = gait(&config, 6.0);
    let mut raised = warnings_raised(&config, &beyond);
    raised.sort_by_key(|w| w.code());
    assert_eq!(
        raised,
        [Warning::DeadTimeOutsideBand, Warning::DeadTimeAtSearchLimit]
    );
    // None of them is a trip.
    for run in [&inside, &outside, &beyond] {
        assert!(run.records.iter().all(|r| r.fault_code == 0));
    }
}
