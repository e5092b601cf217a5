//! The Smith predictor with the nonlinear internal model (paper Eqs. 19-20), whose
//! correction may be smoothed to a bandwidth ([`CorrectionFilter`]).

use ehs_model::{Derived, Plant, PlantParams, PlantState, samples_for};

use crate::Measurement;
use crate::correction::CorrectionFilter;
use crate::history::StateHistory;
use crate::params::{EstimatorParams, PredictorParams};

/// Y(t) = y_model(t) + F [y_measured(t) - y_model(t - tau)] for every state the law uses.
///
/// The internal model is the plant model itself (nominal, or adapted online), driven by
/// the current actually applied; its past states are kept in a ring buffer allocated at
/// construction, long enough for the largest dead time it may be asked to compensate.
/// Speed has no sensor: its correction is the speed of the angle correction. Without a
/// pressure sensor the P_L correction follows from the correction's acceleration.
#[derive(Clone, Debug)]
pub struct SmithPredictor {
    model: Plant,
    /// The model's coefficients before any adaptation.
    nominal: Derived,
    history: StateHistory,
    /// The dead time compensated, samples.
    delay: usize,
    /// External torque the model assumes, opposing positive angles, N m.
    external_torque_nm: f64,
    correction: CorrectionFilter,
    estimator: EstimatorParams,
    /// The measured-minus-model gap of the last update, unfiltered.
    raw: PlantState,
    /// Share of the smoothed gap moved into the model each period (re-anchoring), and
    /// the sum of those moves: the history is stored net of it, so that a move shifts
    /// the model's whole past with its present and the gap stays consistent.
    anchor_gain: f64,
    anchored: PlantState,
    period_s: f64,
    use_pressure: bool,
    /// False until the first update after a reset: the model state is then already the
    /// state at that update's sampling instant and must not be advanced.
    primed: bool,
}

impl SmithPredictor {
    /// A predictor for the nominal plant `plant` (its `dead_time_s` is the delay to
    /// compensate), control period `period_s`, that may later be asked to compensate
    /// dead times up to `max_delay_samples`.
    pub fn new(
        plant: &PlantParams,
        options: &PredictorParams,
        estimator: &EstimatorParams,
        period_s: f64,
        use_pressure: bool,
        max_delay_samples: usize,
    ) -> Self {
        let model_params = PlantParams {
            rk4_step_s: period_s / f64::from(options.model_substeps.max(1)),
            ..plant.clone()
        };
        let delay = samples_for(plant.dead_time_s, period_s);
        let history = StateHistory::new(max_delay_samples.max(delay), PlantState::default());
        let model = Plant::new(&model_params);
        Self {
            nominal: *model.coeffs(),
            model,
            history,
            delay,
            external_torque_nm: 0.0,
            correction: CorrectionFilter::new(options, estimator, period_s),
            estimator: *estimator,
            raw: PlantState::default(),
            anchor_gain: anchor_gain(options.anchor_hz, period_s),
            anchored: PlantState::default(),
            period_s,
            use_pressure,
            primed: false,
        }
    }

    /// Applies new correction settings without touching the model or its history (the
    /// correction restarts from zero: bumpless while the model is right). Allocates
    /// nothing.
    pub fn set_filter(&mut self, options: &PredictorParams) {
        self.correction = CorrectionFilter::new(options, &self.estimator, self.period_s);
        self.anchor_gain = anchor_gain(options.anchor_hz, self.period_s);
    }

    /// Compensates `samples` of dead time from the next update on (at most the
    /// largest dead time given at construction).
    pub fn set_delay(&mut self, samples: usize) {
        self.delay = samples.min(self.history.max_age());
    }

    /// The model's coefficients before any adaptation.
    pub fn nominal(&self) -> &Derived {
        &self.nominal
    }

    /// Replaces the model's coefficients from the next update on: an adapted model.
    pub fn set_model(&mut self, coeffs: Derived) {
        self.model.set_coeffs(coeffs);
    }

    /// Sets the external torque the model assumes from the next update on (N m,
    /// opposing positive angles).
    pub fn set_external_torque(&mut self, external_torque_nm: f64) {
        self.external_torque_nm = external_torque_nm;
    }

    /// Re-seeds model, history and correction from a measured state (bumpless start).
    pub fn reset(&mut self, state: PlantState) {
        self.model.set_state(state);
        self.history.fill(state);
        self.correction.reset();
        self.raw = PlantState::default();
        self.anchored = PlantState::default();
        self.primed = false;
    }

    /// Advances the model over the last period with the current that was applied, then
    /// returns the delay-compensated state for the law.
    pub fn update(&mut self, y: &Measurement) -> PlantState {
        if self.primed {
            self.model
                .advance(y.applied_current_a, self.external_torque_nm, self.period_s);
        }
        self.primed = true;
        let now = self.model.state();
        self.history.push(minus(now, self.anchored));
        let then = plus(self.history.ago(self.delay), self.anchored);

        let d_theta = y.theta_rad - then.theta_rad;
        let gap = self.correction.angle(d_theta);
        let m = self.model.coeffs();
        let d_pl = match (self.use_pressure, y.pl_pa) {
            (true, Some(pl)) => pl - then.pl_pa,
            // From the mechanical equation: the pressure gap that explains the
            // correction's acceleration, speed and gravity-torque gap.
            _ => {
                let d_gravity = m.gravity_torque * (y.theta_rad.sin() - then.theta_rad.sin());
                (m.j * gap.alpha_rad_s2 + m.b * gap.omega_rad_s + d_gravity) / m.a1r
            }
        };
        self.raw = PlantState {
            theta_rad: d_theta,
            omega_rad_s: gap.omega_rad_s,
            pl_pa: d_pl,
            xv_m: 0.0,
        };
        let pl_gap = self.correction.pressure(d_pl);
        let predicted = PlantState {
            theta_rad: now.theta_rad + gap.theta_rad,
            omega_rad_s: now.omega_rad_s + gap.omega_rad_s,
            pl_pa: now.pl_pa + pl_gap,
            xv_m: now.xv_m,
        };
        if self.anchor_gain > 0.0 {
            // Move the model (and its past) a little towards the plant, so that it runs
            // where the plant runs: gravity and the orifice are nonlinear, and a model
            // offset by an early error would otherwise drift with them.
            let g = self.anchor_gain;
            let shift = PlantState {
                theta_rad: g * gap.theta_rad,
                omega_rad_s: g * gap.omega_rad_s,
                pl_pa: g * pl_gap,
                xv_m: 0.0,
            };
            self.model.set_state(plus(now, shift));
            self.anchored = plus(self.anchored, shift);
            self.correction.shift(&shift);
        }
        predicted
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
        self.delay
    }
}

/// Per-period gain of re-anchoring at `hz` (0: none).
fn anchor_gain(hz: f64, period_s: f64) -> f64 {
    if hz > 0.0 {
        crate::correction::low_pass_gain(hz, period_s)
    } else {
        0.0
    }
}

fn plus(a: PlantState, b: PlantState) -> PlantState {
    PlantState {
        theta_rad: a.theta_rad + b.theta_rad,
        omega_rad_s: a.omega_rad_s + b.omega_rad_s,
        pl_pa: a.pl_pa + b.pl_pa,
        xv_m: a.xv_m + b.xv_m,
    }
}

fn minus(a: PlantState, b: PlantState) -> PlantState {
    PlantState {
        theta_rad: a.theta_rad - b.theta_rad,
        omega_rad_s: a.omega_rad_s - b.omega_rad_s,
        pl_pa: a.pl_pa - b.pl_pa,
        xv_m: a.xv_m - b.xv_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_model::DeadTime;

    fn setup(delay_s: f64, substeps: u32) -> (PlantParams, SmithPredictor) {
        let plant = PlantParams {
            dead_time_s: delay_s,
            ..PlantParams::default()
        };
        let options = PredictorParams {
            model_substeps: substeps,
            correction_hz: 0.0,
            anchor_hz: 0.0,
        };
        let sp = SmithPredictor::new(&plant, &options, &EstimatorParams::default(), 1e-3, true, 0);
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
    fn retuning_to_the_plain_predictor_passes_a_correction_ramp_as_it_is() {
        let plant = PlantParams {
            dead_time_s: 0.05,
            ..PlantParams::default()
        };
        let smooth = PredictorParams {
            correction_hz: 2.0,
            anchor_hz: 0.0,
            ..PredictorParams::default()
        };
        let mut sp =
            SmithPredictor::new(&plant, &smooth, &EstimatorParams::default(), 1e-3, true, 0);
        sp.reset(PlantState::default());
        sp.set_filter(&PredictorParams {
            correction_hz: 0.0,
            anchor_hz: 0.0,
            ..smooth
        });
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
    fn a_smoothed_correction_settles_on_a_step_with_little_overshoot() {
        let plant = PlantParams::default();
        let options = PredictorParams {
            correction_hz: 2.0,
            anchor_hz: 0.0,
            ..PredictorParams::default()
        };
        let mut sp =
            SmithPredictor::new(&plant, &options, &EstimatorParams::default(), 1e-3, true, 0);
        sp.reset(PlantState::default());
        let y = Measurement {
            theta_rad: 0.01,
            pl_pa: Some(0.0),
            applied_current_a: 0.0,
        };
        let first = sp.update(&y).theta_rad;
        assert!((0.0..1e-4).contains(&first), "{first}");
        let mut x = first;
        for _ in 0..3000 {
            x = sp.update(&y).theta_rad;
            assert!(x <= 0.01 * 1.2, "{x}");
        }
        assert!((x - 0.01).abs() < 1e-5, "{x}");
        assert!(
            (sp.divergence().theta_rad - 0.01).abs() < 1e-12,
            "the gap is reported raw"
        );
    }
}
