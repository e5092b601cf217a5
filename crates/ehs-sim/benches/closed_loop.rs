//! One simulated second of the SMC-SP closed loop at the paper's 0.1 s dead time.

use criterion::{Criterion, criterion_group, criterion_main};
use ehs_control::ControllerParams;
use ehs_model::PlantParams;
use ehs_sim::closed_loop::{Case, run};
use ehs_sim::disturbance::Disturbance;
use ehs_sim::noise::NoiseSpec;
use ehs_trajectory::Sine;
use std::hint::black_box;

fn closed_loop_second(c: &mut Criterion) {
    let plant = PlantParams {
        dead_time_s: 0.1,
        ..PlantParams::default()
    };
    let sine = Sine::new(10f64.to_radians(), 20f64.to_radians(), 1.0).expect("valid sine");
    let no_push = Disturbance::default();
    let case = Case {
        plant: plant.clone(),
        nominal: plant,
        controller: ControllerParams::default(),
        trajectory: &sine,
        duration_s: 1.0,
        noise: NoiseSpec::default(),
        disturbance: &no_push,
        drift: Default::default(),
    };
    c.bench_function("closed_loop_smc_sp_1s", |b| {
        b.iter(|| {
            let mut last = 0.0;
            let outcome = run(&case, |s| last = s.theta_true_rad);
            black_box((outcome, last))
        })
    });
}

criterion_group!(benches, closed_loop_second);
criterion_main!(benches);
