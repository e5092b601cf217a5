//! The `[controller]` section of the config.

mod adaptation;

use ehs_model::{Invalid, check_positive, check_range};
use serde::{Deserialize, Serialize};

pub use adaptation::AdaptationParams;

/// Which control law runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Sliding mode control on the (delayed) measured state.
    Smc,
    /// Sliding mode control on the Smith-predicted state (the paper's SMC-SP).
    SmcSp,
    /// PID on the Smith-predicted state: the industrial baseline.
    PidSp,
}

impl ControllerKind {
    /// The name used on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            Self::Smc => "smc",
            Self::SmcSp => "smc-sp",
            Self::PidSp => "pid-sp",
        }
    }

    /// Parses a command-line name (`smc`, `smc-sp`, `pid-sp`).
    pub fn from_name(s: &str) -> Option<Self> {
        [Self::Smc, Self::SmcSp, Self::PidSp]
            .into_iter()
            .find(|k| k.name() == s)
    }
}

/// Controller configuration: which law, its gains, the predictor and the estimator.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerParams {
    /// The control law.
    pub kind: ControllerKind,
    /// Control period, s.
    pub period_s: f64,
    /// Use the measured load pressure P_L = P1 - eta*P2 (false: estimate it).
    pub use_pressure: bool,
    /// Sliding mode gains.
    pub smc: SmcGains,
    /// PID gains (pid-sp).
    pub pid: PidGains,
    /// Smith predictor options.
    pub predictor: PredictorParams,
    /// Velocity (and P_L) estimator.
    pub estimator: EstimatorParams,
    /// Online estimation of the dead time and the flow gain (the robust SMC-SP).
    pub adaptation: AdaptationParams,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            kind: ControllerKind::SmcSp,
            period_s: 1.0e-3,
            use_pressure: true,
            smc: SmcGains::default(),
            pid: PidGains::default(),
            predictor: PredictorParams::default(),
            estimator: EstimatorParams::default(),
            adaptation: AdaptationParams::default(),
        }
    }
}

/// Sliding surface S = e_dd + lambda2 e_d + lambda1 e and switching law -K sat(S/phi).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct SmcGains {
    /// Surface gain on the angle error, 1/s^2.
    pub lambda1: f64,
    /// Surface gain on the speed error, 1/s.
    pub lambda2: f64,
    /// Switching gain, rad/s^3.
    pub K: f64,
    /// Boundary-layer width, rad/s^2 (0 = the paper's sgn).
    pub phi: f64,
}

impl Default for SmcGains {
    fn default() -> Self {
        Self {
            lambda1: 3600.0,
            lambda2: 120.0,
            K: 5000.0,
            phi: 5.0,
        }
    }
}

/// PID gains on the predicted angle error, acting directly on the valve current.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain, A/rad.
    pub kp_a_per_rad: f64,
    /// Integral gain, A/(rad s).
    pub ki_a_per_rad_s: f64,
    /// Derivative gain, A s/rad.
    pub kd_a_s_per_rad: f64,
    /// Speed feed-forward, A s/rad (the reference speed times this).
    pub kff_a_s_per_rad: f64,
    /// Anti-windup clamp on the integral term, A.
    pub integral_limit_a: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp_a_per_rad: 0.03,
            ki_a_per_rad_s: 0.05,
            kd_a_s_per_rad: 0.0,
            kff_a_s_per_rad: 1.7e-3,
            integral_limit_a: 0.003,
        }
    }
}

/// Smith predictor options.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorParams {
    /// Bandwidth of the correction, Hz (0: the measured correction as it is, the
    /// paper's plain predictor). The correction is the model's error one dead time ago:
    /// with a model adapted online it changes slowly, and smoothing it keeps sensor
    /// noise and quantisation out of the valve command.
    pub correction_hz: f64,
    /// Rate at which the model is moved towards the plant by its (smoothed) correction,
    /// Hz (0: never, the paper's predictor): keeps the model at the plant's operating
    /// point, where gravity and the orifice are what the plant sees.
    pub anchor_hz: f64,
    /// RK4 substeps per control period for the internal model (3 at 1 kHz: h = 0.33 ms,
    /// well inside RK4's stability limit even in the orifice's laminar band).
    pub model_substeps: u32,
}

impl Default for PredictorParams {
    fn default() -> Self {
        Self {
            correction_hz: 4.0,
            anchor_hz: 1.0,
            model_substeps: 3,
        }
    }
}

/// Which estimator derives speed (and, without a pressure sensor, P_L) from the angle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    /// Steady-state Kalman filter on a constant-acceleration (white jerk) model.
    Kalman,
}

/// Estimator options.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorParams {
    /// Estimator kind.
    pub kind: EstimatorKind,
    /// Spectral density of the white jerk driving the model, rad^2/s^5.
    pub jerk_psd: f64,
    /// Standard deviation of the angle measurement noise, rad (the CAN resolution of
    /// 1e-4 rad gives 2.9e-5 rad of quantisation noise).
    pub angle_noise_rad: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            kind: EstimatorKind::Kalman,
            jerk_psd: 1.0e6,
            angle_noise_rad: 2.9e-5,
        }
    }
}

impl ControllerParams {
    /// Rejects non-finite and out-of-range values; keys are given with their sub-table
    /// prefix, e.g. `smc.K`.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("period_s", self.period_s, 1.0e-4, 0.1)?;
        let g = &self.smc;
        check_positive("smc.lambda1", g.lambda1, 1.0e8)?;
        check_positive("smc.lambda2", g.lambda2, 1.0e5)?;
        check_range("smc.K", g.K, 0.0, 1.0e8)?;
        check_range("smc.phi", g.phi, 0.0, 1.0e6)?;
        if g.lambda2 * g.lambda2 < g.lambda1 {
            // s^2 + lambda2 s + lambda1 is stable for any positive gains, but a surface
            // damped below 0.5 rings on every reference change: a tuning error.
            return Err(Invalid::new(
                "smc.lambda2",
                format!(
                    "surface too underdamped: lambda2^2 = {} < lambda1 = {}",
                    g.lambda2 * g.lambda2,
                    g.lambda1
                ),
            ));
        }
        let p = &self.pid;
        check_range("pid.kp_a_per_rad", p.kp_a_per_rad, 0.0, 10.0)?;
        check_range("pid.ki_a_per_rad_s", p.ki_a_per_rad_s, 0.0, 100.0)?;
        check_range("pid.kd_a_s_per_rad", p.kd_a_s_per_rad, 0.0, 1.0)?;
        check_range("pid.kff_a_s_per_rad", p.kff_a_s_per_rad, 0.0, 1.0)?;
        check_range("pid.integral_limit_a", p.integral_limit_a, 0.0, 10.0)?;
        // The smoothing's post stage runs at 5x the bandwidth: keep it below Nyquist.
        let nyquist = 0.5 / self.period_s;
        check_range(
            "predictor.correction_hz",
            self.predictor.correction_hz,
            0.0,
            nyquist / 5.0,
        )?;
        if !(1..=100).contains(&self.predictor.model_substeps) {
            return Err(Invalid::new(
                "predictor.model_substeps",
                format!("must be in 1..=100, got {}", self.predictor.model_substeps),
            ));
        }
        check_positive("estimator.jerk_psd", self.estimator.jerk_psd, 1.0e16)?;
        check_positive(
            "estimator.angle_noise_rad",
            self.estimator.angle_noise_rad,
            1.0,
        )?;
        check_range(
            "predictor.anchor_hz",
            self.predictor.anchor_hz,
            0.0,
            nyquist / 5.0,
        )?;
        self.adaptation.validate(self.period_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        ControllerParams::default().validate().unwrap();
    }

    #[test]
    fn bad_values_are_named() {
        let mut p = ControllerParams::default();
        p.smc.K = f64::INFINITY;
        assert_eq!(p.validate().unwrap_err().key, "smc.K");
        let mut p = ControllerParams::default();
        p.predictor.correction_hz = 900.0;
        assert_eq!(p.validate().unwrap_err().key, "predictor.correction_hz");
        let mut p = ControllerParams::default();
        p.smc.lambda2 = 10.0;
        assert_eq!(p.validate().unwrap_err().key, "smc.lambda2");
    }

    #[test]
    fn kinds_round_trip_their_names() {
        for k in [
            ControllerKind::Smc,
            ControllerKind::SmcSp,
            ControllerKind::PidSp,
        ] {
            assert_eq!(ControllerKind::from_name(k.name()), Some(k));
        }
        assert_eq!(ControllerKind::from_name("lqr"), None);
    }
}
