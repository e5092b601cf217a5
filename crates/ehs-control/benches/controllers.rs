//! One step of each controller at the paper's 0.1 s dead time, in a closed loop with the
//! plant so that the online estimators work as they do on a rig (a valve 20 % weaker than
//! the model, the sine of the paper); only the step is timed.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use ehs_control::{Controller, ControllerKind, ControllerParams, Measurement, RefSample, build};
use ehs_model::{DeadTime, Plant, PlantParams, PlantState};

/// A closed loop whose controller step is what the benchmark times.
struct Loop {
    plant: Plant,
    delay: DeadTime<PlantState>,
    controller: Box<dyn Controller>,
    applied: f64,
    k: u64,
}

impl Loop {
    /// `robust`: the default robust SMC-SP's predictor; otherwise the paper's (fixed
    /// model, no correction, no re-anchoring).
    fn new(kind: ControllerKind, robust: bool) -> Self {
        let model = PlantParams {
            dead_time_s: 0.1,
            ..PlantParams::default()
        };
        let plant = PlantParams {
            Kv: 0.8 * model.Kv,
            ..model.clone()
        };
        let mut params = ControllerParams {
            kind,
            ..ControllerParams::default()
        };
        if !robust {
            params.adaptation.enabled = false;
            params.predictor.correction_hz = 0.0;
            params.predictor.anchor_hz = 0.0;
        }
        let mut controller = build(&params, &model);
        let start = PlantState {
            theta_rad: 10f64.to_radians(),
            pl_pa: plant.gravity_torque * 10f64.to_radians().sin() / plant.derived().a1r,
            ..PlantState::default()
        };
        let mut p = Plant::new(&plant);
        p.set_state(start);
        controller.reset(&Measurement {
            theta_rad: start.theta_rad,
            pl_pa: Some(start.pl_pa),
            applied_current_a: 0.0,
        });
        let mut l = Self {
            plant: p,
            delay: DeadTime::from_seconds(0.1, 1e-3, start),
            controller,
            applied: 0.0,
            k: 0,
        };
        // Past the start-up: the estimators have converged.
        for _ in 0..3000 {
            l.period();
        }
        l
    }

    /// One period; returns the time the controller's step took.
    fn period(&mut self) -> Duration {
        let t = self.k as f64 * 1e-3;
        self.k += 1;
        let seen = self.delay.push(self.plant.state());
        let y = Measurement {
            theta_rad: seen.theta_rad,
            pl_pa: Some(seen.pl_pa),
            applied_current_a: self.applied,
        };
        let (a, w) = (20f64.to_radians(), std::f64::consts::TAU);
        let r = RefSample {
            pos_rad: 10f64.to_radians() + a * (w * t).sin(),
            vel_rad_s: a * w * (w * t).cos(),
            acc_rad_s2: -a * w * w * (w * t).sin(),
            jerk_rad_s3: -a * w * w * w * (w * t).cos(),
        };
        let started = Instant::now();
        let u = black_box(self.controller.step(black_box(&y), black_box(&r)));
        let took = started.elapsed();
        self.plant.advance(u, 0.0, 1e-3);
        self.applied = self.plant.coeffs().saturate_current(u);
        took
    }
}

fn controller_steps(c: &mut Criterion) {
    for (kind, robust, name) in [
        (ControllerKind::Smc, false, "smc_step"),
        (ControllerKind::SmcSp, true, "smc-sp_step"),
        (ControllerKind::SmcSp, false, "smc-sp_paper_step"),
        (ControllerKind::PidSp, true, "pid-sp_step"),
    ] {
        let mut l = Loop::new(kind, robust);
        c.bench_function(name, |b| {
            b.iter_custom(|iters| (0..iters).map(|_| l.period()).sum())
        });
    }
}

criterion_group!(benches, controller_steps);
criterion_main!(benches);
