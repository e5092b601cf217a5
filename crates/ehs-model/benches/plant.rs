//! One plant tick: 1 ms of integration in 10 RK4 substeps.

use criterion::{Criterion, criterion_group, criterion_main};
use ehs_model::{Plant, PlantParams};
use std::hint::black_box;

fn plant_tick(c: &mut Criterion) {
    let params = PlantParams::default();
    let mut plant = Plant::new(&params);
    let mut k = 0u32;
    c.bench_function("plant_tick_1ms_10_substeps", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let u = 0.004 * (f64::from(k % 1000) * 6.283e-3).sin();
            plant.advance(black_box(u), 0.0, black_box(1e-3));
            black_box(plant.state())
        })
    });
}

criterion_group!(benches, plant_tick);
criterion_main!(benches);
