//! Tests of the bank on a simulated plant driven open loop.
use super::*;
use ehs_model::{FractionalDeadTime, Plant, PlantParams, PlantState};

/// Drives a plant open loop with a 1 Hz current (a weak angle feedback keeps it in
/// range), feeds the bank the delayed, noisy measurement; returns the bank.
fn identify(
    plant: &PlantParams,
    model: &PlantParams,
    noise_rad: f64,
    seconds: f64,
) -> DelayGainBank {
    identify_with(plant, model, noise_rad, seconds, 1.0, 0.0)
}

/// As [`identify`], the valve's flow acting with `sign` on the commanded current, a
/// second tone of relative size `excite` added to the current.
fn identify_with(
    plant: &PlantParams,
    model: &PlantParams,
    noise_rad: f64,
    seconds: f64,
    sign: f64,
    excite: f64,
) -> DelayGainBank {
    let period = 1e-3;
    let mut p = Plant::new(plant);
    let start = PlantState {
        pl_pa: plant.gravity_torque * 0.0f64.sin() / plant.derived().a1r,
        ..PlantState::default()
    };
    p.set_state(start);
    let mut delay = FractionalDeadTime::new(plant.dead_time_s, period, start);
    let nominal = ehs_model::samples_for(model.dead_time_s, period);
    let mut bank = DelayGainBank::new(
        model.derived(),
        nominal,
        period,
        &AdaptationParams::default(),
    );
    bank.restart(0.0, start.pl_pa);
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    let mut gauss = move || {
        // Box-Muller on a xorshift: deterministic test noise.
        let mut uni = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let (a, b) = (uni().max(1e-300), uni());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    };
    let mut u = 0.0;
    let steps = (seconds / period) as usize;
    for k in 0..steps {
        let seen = delay.push(p.state());
        bank.update(seen.theta_rad + noise_rad * gauss(), seen.pl_pa, u);
        let t = k as f64 * period;
        let w = 2.0 * std::f64::consts::PI * t;
        // Without the second tone, 1 Hz; with it, a slow wide swing (gravity) and a
        // quick small one (inertia).
        let slow = if excite > 0.0 { 0.25 } else { 1.0 };
        u = 0.003 * (slow * w).cos() + excite * 0.002 * (3.0 * w).sin()
            - 0.02 * p.state().theta_rad;
        p.advance(sign * u, 0.0, period);
    }
    bank
}

fn at_delay(dead_time_s: f64) -> PlantParams {
    PlantParams {
        dead_time_s,
        ..PlantParams::default()
    }
}

#[test]
fn finds_the_dead_time_and_the_gain_of_an_exact_model_with_and_without_noise() {
    let e = identify(&at_delay(0.1), &at_delay(0.1), 0.0, 8.0).estimate();
    assert_eq!(e.delay_samples, 100, "{e:?}");
    assert!((e.delay_fractional_samples - 100.0).abs() < 0.2, "{e:?}");
    assert!((e.gain - 1.0).abs() < 0.01, "{e:?}");
    assert!(e.converged && !e.at_limit);
    // Angle noise of 1e-3 rad (ten CAN steps): within a sample.
    let e = identify(&at_delay(0.1), &at_delay(0.1), 1e-3, 8.0).estimate();
    assert!(e.delay_samples.abs_diff(100) <= 1, "{e:?}");
    assert!((e.gain - 1.0).abs() < 0.01, "{e:?}");
}

#[test]
fn finds_a_wrong_dead_time_and_flow_gain_together() {
    let plant = PlantParams {
        Kv: 0.8 * PlantParams::default().Kv,
        ..at_delay(0.107)
    };
    let e = identify(&plant, &at_delay(0.1), 0.0, 8.0).estimate();
    assert_eq!(e.delay_samples, 107, "{e:?}");
    assert!((e.delay_fractional_samples - 107.0).abs() < 0.2, "{e:?}");
    assert!((e.gain * e.supply.sqrt() - 0.8).abs() < 0.01, "{e:?}");
    // Between samples: 107.5 ms reads as 107.5 samples (to a few tenths).
    let plant = PlantParams {
        Kv: 0.8 * PlantParams::default().Kv,
        ..at_delay(0.1075)
    };
    let e = identify(&plant, &at_delay(0.1), 0.0, 8.0).estimate();
    assert!((e.delay_fractional_samples - 107.5).abs() < 0.5, "{e:?}");
    // Beyond the search band the estimate sits at its end and says so.
    let e = identify(&at_delay(0.13), &at_delay(0.1), 0.0, 8.0).estimate();
    assert_eq!(e.delay_samples, 112, "{e:?}");
    assert!(e.at_limit);
}

#[test]
fn a_wrong_supply_gives_the_dead_time_and_the_flow_at_the_operating_point() {
    // The supply scales the flow by sqrt(Ps -+ P_L): mostly as the flow gain does,
    // and only the load-dependent rest tells them apart, weakly on a sine. What the
    // predictor needs is their product, g sqrt(s): that is found.
    for (supply, gain) in [(0.8, 1.0), (1.25, 0.9)] {
        let nominal = PlantParams::default();
        let plant = PlantParams {
            Ps: supply * nominal.Ps,
            Kv: gain * nominal.Kv,
            ..at_delay(0.105)
        };
        let e = identify(&plant, &at_delay(0.1), 0.0, 8.0).estimate();
        assert_eq!(e.delay_samples, 105, "{e:?}");
        let effective = e.gain * e.supply.sqrt();
        assert!((effective - gain * supply.sqrt()).abs() < 0.01, "{e:?}");
    }
}

#[test]
fn a_larger_leakage_barely_moves_the_dead_time_and_the_gain() {
    // Leakage is not estimated online: its flow follows P_L, as a dead-time error's
    // does on a sine, so the two could not be told apart there.
    let plant = PlantParams {
        Ci: 4.0 * PlantParams::default().Ci,
        ..at_delay(0.1)
    };
    let e = identify(&plant, &at_delay(0.1), 0.0, 8.0).estimate();
    assert!(e.delay_samples.abs_diff(100) <= 1, "{e:?}");
    assert!((e.gain - 1.0).abs() < 0.03, "{e:?}");
}

#[test]
fn learns_nothing_while_the_valve_is_closed() {
    let params = AdaptationParams::default();
    let m = PlantParams::default().derived();
    let mut bank = DelayGainBank::new(m, 100, 1e-3, &params);
    bank.restart(0.1, 1.0e6);
    let before = bank.estimate();
    for k in 0..5000 {
        // A joint at rest whose pressure drifts: nothing the valve did.
        bank.update(0.1, 1.0e6 + f64::from(k), 0.0);
    }
    let after = bank.estimate();
    assert_eq!(before.gain, after.gain);
    assert_eq!(before.delay_samples, after.delay_samples);
    assert!(!after.converged);
}

#[test]
fn a_reversed_valve_gives_a_negative_gain() {
    let e = identify_with(&at_delay(0.1), &at_delay(0.1), 0.0, 4.0, -1.0, 0.0).estimate();
    assert!(e.gain < 0.0, "{e:?}");
}
