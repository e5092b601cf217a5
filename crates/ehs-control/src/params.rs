//! The `[controller]` section of the config.

use ehs_model::{Invalid, check_positive, check_range};
use serde::Deserialize;

/// Which control law runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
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
#[derive(Clone, Debug, PartialEq, Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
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

/// Online estimation of the dead time and the valve's flow gain from the delayed
/// measurements, feeding the predictor's model and the law (`docs/robust-control.md`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptationParams {
    /// Estimate online (false: the paper's fixed model).
    pub enabled: bool,
    /// Candidate dead times span this far either side of `[plant] dead_time_s`, s.
    pub dead_time_search_s: f64,
    /// Window of the load-pressure equation, samples.
    pub window_samples: usize,
    /// RLS forgetting factor per period (0.999: a memory of about 1 s at 1 kHz).
    pub forgetting: f64,
    /// Prior standard deviation of the relative flow gain: the weight that keeps it at
    /// the model's value where the data do not say otherwise.
    pub flow_gain_prior_std: f64,
    /// Prior standard deviation of the relative supply pressure.
    pub supply_prior_std: f64,
    /// Prior standard deviation of the relative compliance (1/kh: volume over bulk
    /// modulus).
    pub compliance_prior_std: f64,
    /// Time constant of the residuals that choose the dead time, s.
    pub residual_time_constant_s: f64,
    /// A candidate dead time takes over when its residual has been the smallest for
    /// this much excited time, s.
    pub dead_time_dwell_s: f64,
    /// The estimators learn only while the valve's flow moves the joint by at least this
    /// mean speed over the window, rad/s (a hold or a closed valve teaches nothing).
    pub min_excitation: f64,
    /// Smallest plausible flow gain, relative to the model's: below it the valve is
    /// taken as broken (fault), not adapted to.
    pub flow_gain_min: f64,
    /// Largest plausible flow gain, relative to the model's.
    pub flow_gain_max: f64,
    /// Plausible supply pressure, relative to the model's: outside (a failing pump, a
    /// blocked line) a fault.
    pub supply_min: f64,
    /// Largest plausible supply pressure, relative to the model's.
    pub supply_max: f64,
    /// The inertia is plausible within this factor of the model's either way.
    pub inertia_ratio_max: f64,
    /// Excited time before the estimates are applied, s.
    pub converge_after_s: f64,
    /// Half-length of the mechanics estimator's triangular filter, samples.
    pub mechanics_window_samples: usize,
    /// Prior standard deviations of the relative inertia, damping and gravity (1/J,
    /// B/J, g/J relative to the model's) and of the external torque (N m): how far the
    /// estimates may wander where the motion does not excite them.
    pub mechanics_prior_std: [f64; 4],
    /// Bandwidth of the observer of external torques the learnt mechanics do not
    /// explain (a push), Hz (0: off).
    pub push_observer_hz: f64,
}

impl Default for AdaptationParams {
    fn default() -> Self {
        Self {
            enabled: true,
            dead_time_search_s: 0.012,
            window_samples: 20,
            forgetting: 0.999,
            flow_gain_prior_std: 5.0,
            supply_prior_std: 0.3,
            compliance_prior_std: 0.5,
            residual_time_constant_s: 0.5,
            dead_time_dwell_s: 0.3,
            min_excitation: 0.05,
            flow_gain_min: 0.5,
            flow_gain_max: 2.0,
            supply_min: 0.5,
            supply_max: 1.5,
            inertia_ratio_max: 2.0,
            converge_after_s: 0.1,
            mechanics_window_samples: 40,
            mechanics_prior_std: [0.5, 1.0, 0.5, 20.0],
            push_observer_hz: 10.0,
        }
    }
}

/// Which estimator derives speed (and, without a pressure sensor, P_L) from the angle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    /// Steady-state Kalman filter on a constant-acceleration (white jerk) model.
    Kalman,
}

/// Estimator options.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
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
        Ok(())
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
