//! The Smith predictor with the nonlinear internal model (paper Eqs. 19-20), with an
//! optional filter on the correction (filtered Smith predictor): a linear extrapolation
//! of the correction over the dead time followed by a first-order low-pass.

use ehs_model::{DeadTime, Plant, PlantParams, PlantState};

use crate::Measurement;
use crate::estimator::KalmanEstimator;
use crate::params::{EstimatorParams, PredictorParams};

/// Y(t) = y_model(t) + F(s) [y_measured(t) - y_model(t - tau)] for every state the law uses.
///
/// The internal model is the plant model itself with the nominal parameters, driven by
/// the current actually applied; its past states are kept for the dead time in a ring
/// buffer allocated at construction. Speed has no sensor: its correction is the speed
/// of the angle correction, estimated by a Kalman filter run on the correction signal
/// (zero when the model is exact, whatever the filter's lag). Without a pressure sensor
/// the P_L correction follows from the correction's acceleration.
#[derive(Clone, Debug)]
pub struct SmithPredictor {
    model: Plant,
    history: DeadTime<PlantState>,
    correction_kf: KalmanEstimator,
    filter_gain: f64,
    filtered: PlantState,
    raw: PlantState,
    period_s: f64,
    /// Horizon over which the correction is extrapolated, s (0: none).
    lead_s: f64,
    use_pressure: bool,
    /// False until the first update after a reset: the model state is then already the
    /// state at that update's sampling instant and must not be advanced.
    primed: bool,
}

impl SmithPredictor {
    /// A predictor for the nominal plant `plant` (its `dead_time_s` is the delay to
    /// compensate), control period `period_s`.
    pub fn new(
        plant: &PlantParams,
        options: &PredictorParams,
        estimator: &EstimatorParams,
        period_s: f64,
        use_pressure: bool,
    ) -> Self {
        let model_params = PlantParams {
            rk4_step_s: period_s / f64::from(options.model_substeps.max(1)),
            ..plant.clone()
        };
        let history = DeadTime::from_seconds(plant.dead_time_s, period_s, PlantState::default());
        let mut predictor = Self {
            model: Plant::new(&model_params),
            history,
            correction_kf: KalmanEstimator::new(estimator, period_s),
            filter_gain: 1.0,
            filtered: PlantState::default(),
            raw: PlantState::default(),
            period_s,
            lead_s: 0.0,
            use_pressure,
            primed: false,
        };
        predictor.set_filter(options);
        predictor
    }

    /// Applies the filter options (cut-off and lead) without touching the model or its
    /// history. The lead horizon is the dead time actually compensated (whole periods).
    pub fn set_filter(&mut self, options: &PredictorParams) {
        self.filter_gain = filter_gain(options.filter_hz, self.period_s);
        self.lead_s = if options.lead {
            self.history.samples() as f64 * self.period_s
        } else {
            0.0
        };
    }

    /// Re-seeds model, history and correction from a measured state (bumpless start).
    pub fn reset(&mut self, state: PlantState) {
        self.model.set_state(state);
        self.history.fill(state);
        self.correction_kf.reset(0.0);
        self.filtered = PlantState::default();
        self.raw = PlantState::default();
        self.primed = false;
    }

    /// Advances the model over the last period with the current that was applied, then
    /// returns the delay-compensated state for the law.
    pub fn update(&mut self, y: &Measurement) -> PlantState {
        if self.primed {
            self.model.advance(y.applied_current_a, 0.0, self.period_s);
        }
        self.primed = true;
        let now = self.model.state();
        let then = self.history.push(now);

        let d_theta = y.theta_rad - then.theta_rad;
        let k = self.correction_kf.update(d_theta);
        let m = self.model.coeffs();
        let d_pl = match (self.use_pressure, y.pl_pa) {
            (true, Some(pl)) => pl - then.pl_pa,
            // From the mechanical equation: the pressure gap that explains the
            // correction's acceleration, speed and gravity-torque gap.
            _ => {
                let d_gravity = m.gravity_torque * (y.theta_rad.sin() - then.theta_rad.sin());
                (m.j * k.alpha_rad_s2 + m.b * k.omega_rad_s + d_gravity) / m.a1r
            }
        };
        self.raw = PlantState {
            theta_rad: d_theta,
            omega_rad_s: k.omega_rad_s,
            pl_pa: d_pl,
            xv_m: 0.0,
        };
        // The correction is the model error one dead time ago; with `lead`, the angle
        // correction is extrapolated linearly over the dead time along its estimated
        // rate (a second-order extrapolation was tried and rang: docs/model.md).
        let target = PlantState {
            theta_rad: self.raw.theta_rad + self.lead_s * k.omega_rad_s,
            ..self.raw
        };

        let a = self.filter_gain;
        let f = &mut self.filtered;
        f.theta_rad += a * (target.theta_rad - f.theta_rad);
        f.omega_rad_s += a * (target.omega_rad_s - f.omega_rad_s);
        f.pl_pa += a * (target.pl_pa - f.pl_pa);
        PlantState {
            theta_rad: now.theta_rad + f.theta_rad,
            omega_rad_s: now.omega_rad_s + f.omega_rad_s,
            pl_pa: now.pl_pa + f.pl_pa,
            xv_m: now.xv_m,
        }
    }

    /// The unfiltered gap between what was measured and what the model said one dead
    /// time ago (angle in rad, speed in rad/s, P_L in Pa). A growing gap means the model
    /// no longer describes the plant.
    pub fn divergence(&self) -> PlantState {
        self.raw
    }

    /// The internal model's delay-free state now.
    pub fn model_state(&self) -> PlantState {
        self.model.state()
    }

    /// The dead time compensated, in samples.
    pub fn delay_samples(&self) -> usize {
        self.history.samples()
    }
}

/// Discrete first-order low-pass gain for cut-off `hz` at period `period_s`; 1 (no
/// filtering) for a zero cut-off.
fn filter_gain(hz: f64, period_s: f64) -> f64 {
    if hz > 0.0 {
        1.0 - (-2.0 * std::f64::consts::PI * hz * period_s).exp()
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(delay_s: f64, substeps: u32) -> (PlantParams, SmithPredictor) {
        let plant = PlantParams {
            dead_time_s: delay_s,
            ..PlantParams::default()
        };
        let options = PredictorParams {
            model_substeps: substeps,
            ..PredictorParams::default()
        };
        let sp = SmithPredictor::new(&plant, &options, &EstimatorParams::default(), 1e-3, true);
        (plant, sp)
    }

    /// Runs a plant and a predictor side by side for 1 s of a varying current; returns
    /// the worst |predicted - true| angle.
    fn worst_prediction_error(substeps: u32) -> f64 {
        let (params, mut sp) = setup(0.1, substeps);
        let mut plant = Plant::new(&params);
        let mut delay = DeadTime::from_seconds(0.1, 1e-3, PlantState::default());
        sp.reset(PlantState::default());
        let (mut u, mut worst) = (0.0, 0.0f64);
        for k in 0..1000 {
            let measured = delay.push(plant.state());
            let y = Measurement {
                theta_rad: measured.theta_rad,
                pl_pa: Some(measured.pl_pa),
                applied_current_a: u,
            };
            worst = worst.max((sp.update(&y).theta_rad - plant.state().theta_rad).abs());
            u = 0.004 * (k as f64 * 0.01).sin();
            plant.advance(u, 0.0, 1e-3);
        }
        worst
    }

    #[test]
    fn the_default_model_substep_predicts_as_well_as_the_plants_own() {
        let default = PredictorParams::default().model_substeps;
        assert!(worst_prediction_error(default) < 1e-9);
    }

    #[test]
    fn with_an_exact_model_the_prediction_is_the_true_current_state() {
        let (params, mut sp) = setup(0.1, 10);
        let mut plant = Plant::new(&params);
        let mut delay = DeadTime::from_seconds(0.1, 1e-3, PlantState::default());
        sp.reset(PlantState::default());
        let mut u = 0.0;
        for k in 0..1000 {
            let measured = delay.push(plant.state());
            let y = Measurement {
                theta_rad: measured.theta_rad,
                pl_pa: Some(measured.pl_pa),
                applied_current_a: u,
            };
            let predicted = sp.update(&y);
            let truth = plant.state();
            assert!(
                (predicted.theta_rad - truth.theta_rad).abs() < 1e-12,
                "k={k}"
            );
            assert!((predicted.omega_rad_s - truth.omega_rad_s).abs() < 1e-9);
            assert!(sp.divergence().theta_rad.abs() < 1e-12);
            u = 0.004 * (k as f64 * 0.01).sin();
            plant.advance(u, 0.0, 1e-3);
        }
        assert_eq!(sp.delay_samples(), 100);
    }

    #[test]
    fn a_constant_offset_is_corrected_and_reported() {
        let (_, mut sp) = setup(0.05, 4);
        sp.reset(PlantState::default());
        let mut last = PlantState::default();
        for _ in 0..500 {
            let y = Measurement {
                theta_rad: 0.02,
                pl_pa: Some(0.0),
                applied_current_a: 0.0,
            };
            last = sp.update(&y);
        }
        assert!((last.theta_rad - 0.02).abs() < 1e-9);
        assert!((sp.divergence().theta_rad - 0.02).abs() < 1e-9);
    }

    #[test]
    fn retuning_to_the_plain_predictor_drops_filter_and_lead() {
        let plant = PlantParams {
            dead_time_s: 0.05,
            ..PlantParams::default()
        };
        let filtered = PredictorParams {
            filter_hz: 5.0,
            lead: true,
            ..PredictorParams::default()
        };
        let mut sp =
            SmithPredictor::new(&plant, &filtered, &EstimatorParams::default(), 1e-3, true);
        sp.reset(PlantState::default());
        sp.set_filter(&PredictorParams::default());
        // A correction ramp: with a lead it would be extrapolated; plain passes it as is.
        for k in 0..200 {
            let y = Measurement {
                theta_rad: 1e-4 * f64::from(k),
                pl_pa: Some(0.0),
                applied_current_a: 0.0,
            };
            let predicted = sp.update(&y).theta_rad;
            assert!(
                (predicted - y.theta_rad).abs() < 1e-12,
                "k={k}: {predicted}"
            );
        }
    }

    #[test]
    fn the_filter_smooths_a_correction_step() {
        let plant = PlantParams::default();
        let options = PredictorParams {
            filter_hz: 5.0,
            ..PredictorParams::default()
        };
        let mut sp = SmithPredictor::new(&plant, &options, &EstimatorParams::default(), 1e-3, true);
        sp.reset(PlantState::default());
        let y = Measurement {
            theta_rad: 0.01,
            pl_pa: Some(0.0),
            applied_current_a: 0.0,
        };
        let first = sp.update(&y).theta_rad;
        // One step of a 5 Hz first-order filter at 1 kHz passes ~3 % of the step.
        assert!(first > 0.0 && first < 0.001, "{first}");
        let mut x = first;
        for _ in 0..1000 {
            x = sp.update(&y).theta_rad;
        }
        assert!((x - 0.01).abs() < 1e-6);
    }
}
