//! The trade-off the correction's bandwidth sets: noise and quantisation kept out of the
//! valve (low bandwidth) against a quick recovery from a push (high bandwidth).

use anyhow::Result;
use ehs_config::Config;

use super::matrix::{COMBINED, NOMINAL};
use super::scenario::{Scenario, Target};
use crate::noise::NoiseSpec;

/// Bandwidths tried, Hz.
pub const BANDWIDTHS_HZ: [f64; 7] = [1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0];

/// The figures at one bandwidth.
#[derive(Clone, Copy, Debug)]
pub struct Point {
    /// `[controller.predictor] correction_hz`, Hz.
    pub correction_hz: f64,
    /// Nominal RMS error, deg.
    pub nominal_rmse_deg: f64,
    /// Angle noise 1e-3 rad: the current's total variation against the noise-free run's.
    pub noise_tv_ratio: f64,
    /// Angle noise 1e-3 rad: RMS error, deg.
    pub noise_rmse_deg: f64,
    /// The 20 N m push: RMS error, deg.
    pub push_rmse_deg: f64,
    /// The combined mismatch on the gait: RMS error, deg.
    pub combined_gait_rmse_deg: f64,
}

/// Runs the sweep on `config`.
pub fn sweep(config: &Config) -> Result<Vec<Point>> {
    let none = Target::default();
    let nominal = Scenario::sine(NOMINAL, "", "", none);
    let noisy = Scenario {
        noise: NoiseSpec {
            angle_std_rad: 1e-3,
            pressure_std_pa: 0.0,
            seed: 7,
        },
        ..Scenario::sine("noise", "", "", none)
    };
    let push = Scenario {
        disturbance: vec!["pulse:t=2,torque=20,duration=0.2".into()],
        ..Scenario::sine("push", "", "", none)
    };
    let combined = Scenario {
        trajectory: ehs_trajectory::TrajectorySpec::Gait,
        ..Scenario::sine("combined gait", "", COMBINED, none)
    };
    BANDWIDTHS_HZ
        .iter()
        .map(|&hz| {
            let mut c = config.clone();
            c.controller.predictor.correction_hz = hz;
            let rmse = |s: &Scenario| -> Result<(f64, f64)> {
                let m = s.run(&c, None)?.robust.metrics;
                Ok((m.rmse_deg.unwrap_or(f64::INFINITY), m.control_tv))
            };
            let (nominal_rmse_deg, nominal_tv) = rmse(&nominal)?;
            let (noise_rmse_deg, noise_tv) = rmse(&noisy)?;
            Ok(Point {
                correction_hz: hz,
                nominal_rmse_deg,
                noise_tv_ratio: noise_tv / nominal_tv,
                noise_rmse_deg,
                push_rmse_deg: rmse(&push)?.0,
                combined_gait_rmse_deg: rmse(&combined)?.0,
            })
        })
        .collect()
}
