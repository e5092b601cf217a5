//! One step of each controller at the paper's 0.1 s dead time.

use criterion::{Criterion, criterion_group, criterion_main};
use ehs_control::{ControllerKind, ControllerParams, Measurement, RefSample, build};
use ehs_model::PlantParams;
use std::hint::black_box;

fn controller_steps(c: &mut Criterion) {
    let plant = PlantParams {
        dead_time_s: 0.1,
        ..PlantParams::default()
    };
    for kind in [
        ControllerKind::Smc,
        ControllerKind::SmcSp,
        ControllerKind::PidSp,
    ] {
        let params = ControllerParams {
            kind,
            ..ControllerParams::default()
        };
        let mut controller = build(&params, &plant);
        controller.reset(&Measurement::default());
        let mut k = 0u32;
        c.bench_function(&format!("{}_step", kind.name()), |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let t = f64::from(k % 10_000) * 1e-3;
                let y = Measurement {
                    theta_rad: 0.2 * t.sin(),
                    pl_pa: Some(1.0e5),
                    applied_current_a: 0.001,
                };
                let r = RefSample {
                    pos_rad: 0.2 * t.sin(),
                    vel_rad_s: 0.2 * t.cos(),
                    acc_rad_s2: -0.2 * t.sin(),
                    jerk_rad_s3: -0.2 * t.cos(),
                };
                black_box(controller.step(black_box(&y), black_box(&r)))
            })
        });
    }
}

criterion_group!(benches, controller_steps);
criterion_main!(benches);
