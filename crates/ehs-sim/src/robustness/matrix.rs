//! The matrix of the issue "Robust SMC-SP for a real rig", item 3: every case and its
//! target, sine 10 +- 20 deg at 1 Hz, 0.1 s dead time, the default configuration.

use ehs_model::PlantParams;
use ehs_trajectory::TrajectorySpec;

use super::scenario::{Scenario, Target};
use crate::closed_loop::DeadTimeDrift;
use crate::noise::NoiseSpec;

/// The combined mismatch of the paper study.
pub const COMBINED: &str = "beta_e=0.7,J=1.2,Ci=3,Ce=3,gravity_torque=1.2,B=1.5";
/// The name of the nominal case (the reference of the current's total variation).
pub const NOMINAL: &str = "nominal";

fn target(rmse_max_deg: f64) -> Target {
    Target {
        rmse_max_deg: Some(rmse_max_deg),
        beats_pid: true,
        ..Target::default()
    }
}

fn quiet(rmse_max_deg: f64, tv_ratio_max: f64, tv_reference: &'static str) -> Target {
    Target {
        tv_ratio_max: Some(tv_ratio_max),
        tv_reference: Some(tv_reference),
        ..target(rmse_max_deg)
    }
}

/// Every case.
pub fn scenarios() -> Vec<Scenario> {
    let mut all = vec![Scenario::sine(NOMINAL, "nominal", "", target(0.002))];
    for key in ["Kv", "Ps"] {
        for f in [0.8, 1.25] {
            let name = format!("{key}={f}");
            all.push(Scenario::sine(
                &name,
                "flow gain and supply",
                &name,
                target(0.1),
            ));
        }
    }
    let uncertain = ["J", "B", "beta_e", "Vt", "Ci", "Ce", "gravity_torque"];
    for (keys, factors) in [
        (&uncertain[..], [0.8, 1.25]),
        (
            &["R", "piston_diameter", "rod_diameter", "rho"][..],
            [0.95, 1.05],
        ),
    ] {
        for key in keys {
            for f in factors {
                let name = format!("{key}={f}");
                all.push(Scenario::sine(
                    &name,
                    "one parameter off",
                    &name,
                    target(0.5),
                ));
            }
        }
    }
    all.push(Scenario::sine(
        "combined",
        "combined",
        COMBINED,
        target(0.25),
    ));
    all.push(Scenario {
        trajectory: TrajectorySpec::Gait,
        ..Scenario::sine("combined, gait", "combined", COMBINED, target(0.25))
    });
    for ms in [-10, -5, 5, 10] {
        let factor = 1.0 + f64::from(ms) / 100.0;
        all.push(Scenario::sine(
            &format!("dead time {ms:+} ms"),
            "dead time off",
            &format!("dead_time_s={factor}"),
            quiet(0.1, 3.0, NOMINAL),
        ));
    }
    for (std, limit) in [(1e-4, 0.02), (1e-3, 0.1)] {
        all.push(Scenario {
            noise: NoiseSpec {
                angle_std_rad: std,
                pressure_std_pa: 0.0,
                seed: 7,
            },
            ..Scenario::sine(
                &format!("angle noise {std:e} rad"),
                "noise",
                "",
                quiet(limit, 3.0, NOMINAL),
            )
        });
    }
    all.push(Scenario {
        disturbance: vec!["pulse:t=2,torque=20,duration=0.2".into()],
        ..Scenario::sine(
            "push 20 N m, 0.2 s",
            "push",
            "",
            Target {
                peak_max_deg: Some(0.5),
                ..target(0.1)
            },
        )
    });
    all.push(Scenario {
        plant_edit: with_valve_lag,
        ..Scenario::sine("unmodelled valve lag", "unmodelled", "", target(0.5))
    });
    all.push(Scenario {
        drift: DeadTimeDrift {
            amplitude_s: 0.003,
            period_s: 10.0,
        },
        duration_s: 10.0,
        ..Scenario::sine("dead time drifting +-3 ms", "unmodelled", "", target(0.5))
    });
    all.push(Scenario {
        plant_edit: with_can_resolution,
        ..Scenario::sine(
            "CAN sensor resolution",
            "quantisation",
            "",
            quiet(0.002, 3.0, NOMINAL),
        )
    });
    all
}

fn with_valve_lag(p: &mut PlantParams) {
    p.valve_lag = true;
}

/// The resolution the CAN sensor frame carries: 1e-4 rad, 1 kPa.
pub fn with_can_resolution(p: &mut PlantParams) {
    p.angle_resolution_rad = 1e-4;
    p.pressure_resolution_pa = 1.0e3;
}
