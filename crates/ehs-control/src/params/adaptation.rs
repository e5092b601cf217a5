//! The `[controller.adaptation]` section: online estimation of the plant.

use ehs_model::{Invalid, check_positive, check_range};
use serde::{Deserialize, Serialize};

/// Online estimation of the plant from the delayed measurements (the robust SMC-SP):
/// the dead time, flow gain and supply, leakage and compliance, inertia, damping,
/// gravity and pushes, feeding the predictor's model and the law
/// (`docs/robust-control.md`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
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
    /// Prior standard deviation of the relative leakage.
    pub leakage_prior_std: f64,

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
            leakage_prior_std: 3.0,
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

impl AdaptationParams {
    /// Rejects non-finite and out-of-range values (keys with the `adaptation.` prefix).
    pub fn validate(&self, period_s: f64) -> Result<(), Invalid> {
        check_range(
            "adaptation.dead_time_search_s",
            self.dead_time_search_s,
            0.0,
            0.1,
        )?;
        check_whole("adaptation.window_samples", self.window_samples, 2, 500)?;
        check_range("adaptation.forgetting", self.forgetting, 0.9, 0.99999)?;
        check_positive(
            "adaptation.flow_gain_prior_std",
            self.flow_gain_prior_std,
            100.0,
        )?;
        check_positive("adaptation.supply_prior_std", self.supply_prior_std, 10.0)?;
        check_positive(
            "adaptation.leakage_prior_std",
            self.leakage_prior_std,
            100.0,
        )?;
        check_positive(
            "adaptation.compliance_prior_std",
            self.compliance_prior_std,
            10.0,
        )?;
        check_positive(
            "adaptation.residual_time_constant_s",
            self.residual_time_constant_s,
            100.0,
        )?;
        check_range(
            "adaptation.dead_time_dwell_s",
            self.dead_time_dwell_s,
            0.0,
            100.0,
        )?;
        check_range("adaptation.min_excitation", self.min_excitation, 0.0, 10.0)?;
        check_range("adaptation.flow_gain_min", self.flow_gain_min, 0.0, 1.0)?;
        check_range("adaptation.flow_gain_max", self.flow_gain_max, 1.0, 100.0)?;
        check_range("adaptation.supply_min", self.supply_min, 0.0, 1.0)?;
        check_range("adaptation.supply_max", self.supply_max, 1.0, 10.0)?;
        check_range(
            "adaptation.inertia_ratio_max",
            self.inertia_ratio_max,
            1.0,
            100.0,
        )?;
        check_range(
            "adaptation.converge_after_s",
            self.converge_after_s,
            0.0,
            100.0,
        )?;
        check_whole(
            "adaptation.mechanics_window_samples",
            self.mechanics_window_samples,
            2,
            500,
        )?;
        for (i, &s) in self.mechanics_prior_std.iter().enumerate() {
            check_positive(MECHANICS_PRIOR_KEYS[i], s, 1.0e3)?;
        }
        check_range(
            "adaptation.push_observer_hz",
            self.push_observer_hz,
            0.0,
            0.1 / period_s,
        )
    }
}

/// The keys of `mechanics_prior_std`'s entries, for errors.
const MECHANICS_PRIOR_KEYS: [&str; 4] = [
    "adaptation.mechanics_prior_std[0]",
    "adaptation.mechanics_prior_std[1]",
    "adaptation.mechanics_prior_std[2]",
    "adaptation.mechanics_prior_std[3]",
];

/// Checks that a whole number is within `[lo, hi]`.
fn check_whole(key: &'static str, value: usize, lo: usize, hi: usize) -> Result<(), Invalid> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be in {lo}..={hi}, got {value}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        AdaptationParams::default().validate(1e-3).unwrap();
        let bad = AdaptationParams {
            forgetting: 1.0,
            ..AdaptationParams::default()
        };
        assert_eq!(bad.validate(1e-3).unwrap_err().key, "adaptation.forgetting");
        let bad = AdaptationParams {
            flow_gain_min: 1.5,
            ..AdaptationParams::default()
        };
        assert_eq!(
            bad.validate(1e-3).unwrap_err().key,
            "adaptation.flow_gain_min"
        );
        let bad = AdaptationParams {
            window_samples: 0,
            ..AdaptationParams::default()
        };
        assert_eq!(
            bad.validate(1e-3).unwrap_err().key,
            "adaptation.window_samples"
        );
        let mut bad = AdaptationParams::default();
        bad.mechanics_prior_std[2] = f64::NAN;
        assert_eq!(
            bad.validate(1e-3).unwrap_err().key,
            "adaptation.mechanics_prior_std[2]"
        );
    }
}
