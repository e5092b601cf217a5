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

/// The robust SMC-SP on a plant that is not its model, long enough for every online
/// estimator to run every path: the dead time moving between candidates, the supply
/// re-linearised, leakage and compliance learnt once the dead time settles, the running
/// sums recomputed, a push observed, a hold that teaches nothing.
#[test]
fn the_robust_smc_sp_allocates_nothing_while_it_learns() {
    let model = PlantParams {
        dead_time_s: 0.1,
        ..PlantParams::default()
    };
    let truth = PlantParams {
        Kv: 0.8 * model.Kv,
        Ps: 1.15 * model.Ps,
        Ci: 3.0 * model.Ci,
        J: 1.2,
        dead_time_s: 0.107,
        ..model.clone()
    };
    let mut controller = build(&ControllerParams::default(), &model);
    let mut plant = Plant::new(&truth);
    let mut delay = ehs_model::FractionalDeadTime::new(truth.dead_time_s, 1e-3, plant.state());
    controller.reset(&Measurement::default());
    let before = allocations();
    let mut applied = 0.0;
    for k in 0..12_000 {
        let t = k as f64 * 1e-3;
        let seen = delay.push(plant.state());
        let y = Measurement {
            theta_rad: seen.theta_rad,
            pl_pa: Some(seen.pl_pa),
            applied_current_a: applied,
        };
        // A sine for 8 s, then a hold.
        let (a, w) = (if t < 8.0 { 0.3 } else { 0.0 }, std::f64::consts::TAU);
        let r = RefSample {
            pos_rad: a * (w * t).sin(),
            vel_rad_s: a * w * (w * t).cos(),
            acc_rad_s2: -a * w * w * (w * t).sin(),
            jerk_rad_s3: -a * w * w * w * (w * t).cos(),
        };
        let u = controller.step(&y, &r);
        let push = if (4.0..4.2).contains(&t) { -15.0 } else { 0.0 };
        plant.advance(u, push, 1e-3);
        applied = plant.coeffs().saturate_current(u);
    }
    let used = allocations() - before;
    assert_eq!(used, 0, "allocated {used} times");
    let e = controller.estimates();
    assert!(
        (e.dead_time_s - 0.107).abs() < 1.5e-3,
        "it did learn: {e:?}"
    );
}
