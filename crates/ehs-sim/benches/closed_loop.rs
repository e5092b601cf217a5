//! One simulated second of the SMC-SP closed loop at the paper's 0.1 s dead time: the
//! paper's controller and the default robust one.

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
    let robust = Case {
        plant: plant.clone(),
        nominal: plant,
        controller: ControllerParams::default(),
        trajectory: &sine,
        duration_s: 1.0,
        noise: NoiseSpec::default(),
        disturbance: &no_push,
        drift: Default::default(),
    };
    let mut paper_controller = ControllerParams::default();
    paper_controller.adaptation.enabled = false;
    paper_controller.predictor.correction_hz = 0.0;
    paper_controller.predictor.anchor_hz = 0.0;
    let paper = Case {
        plant: robust.plant.clone(),
        nominal: robust.nominal.clone(),
        controller: paper_controller,
        ..robust
    };
    for (name, case) in [
        ("closed_loop_smc_sp_paper_1s", &paper),
        ("closed_loop_smc_sp_1s", &robust),
    ] {
        c.bench_function(name, |b| {
            b.iter(|| {
                let mut last = 0.0;
                let outcome = run(case, |s| last = s.theta_true_rad);
                black_box((outcome, last))
            })
        });
    }
}

criterion_group!(benches, closed_loop_second);
criterion_main!(benches);
