//! A counting global allocator proves that controller steps and plant ticks allocate
//! nothing.

use ehs_alloc_count::allocations;
use ehs_control::{ControllerKind, ControllerParams, Measurement, RefSample, build};
use ehs_model::{Plant, PlantParams};

#[global_allocator]
static GLOBAL: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before);
    drop(v);
}

#[test]
fn controller_steps_and_plant_ticks_allocate_nothing() {
    let plant_params = PlantParams {
        dead_time_s: 0.1,
        ..PlantParams::default()
    };
    for kind in [
        ControllerKind::Smc,
        ControllerKind::SmcSp,
        ControllerKind::PidSp,
    ] {
        for pressure in [true, false] {
            let params = ControllerParams {
                kind,
                use_pressure: pressure,
                ..ControllerParams::default()
            };
            let mut controller = build(&params, &plant_params);
            let mut plant = Plant::new(&plant_params);
            let y0 = Measurement::default();
            controller.reset(&y0);
            let before = allocations();
            let mut u = 0.0;
            for k in 0..2000 {
                let s = plant.state();
                let y = Measurement {
                    theta_rad: s.theta_rad,
                    pl_pa: pressure.then_some(s.pl_pa),
                    applied_current_a: u,
                };
                let t = k as f64 * 1e-3;
                let r = RefSample {
                    pos_rad: 0.3 * t.sin(),
                    vel_rad_s: 0.3 * t.cos(),
                    acc_rad_s2: -0.3 * t.sin(),
                    jerk_rad_s3: -0.3 * t.cos(),
                };
                u = controller.step(&y, &r);
                plant.advance(u, 0.0, 1e-3);
            }
            let used = allocations() - before;
            assert_eq!(
                used,
                0,
                "{} (pressure {pressure}) allocated {used} times",
                kind.name()
            );
        }
    }
}
