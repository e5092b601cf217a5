//! The Smith predictor with its model adapted online: the dead time it compensates, the
//! model's flow gain and supply pressure from the [`DelayGainBank`], its inertia, damping,
//! gravity and external torque from the [`MechanicsEstimator`], once the data have
//! excited them. The law is given the same model (certainty equivalence). An estimate
//! outside its plausible range is reported, never applied: the model keeps the last
//! plausible one.

use ehs_model::{Derived, PlantParams, PlantState, samples_for};

use crate::delay_gain::{DelayGain, DelayGainBank};
use crate::mechanics::{Mechanics, MechanicsEstimator};
use crate::params::{AdaptationParams, ControllerParams};
use crate::predictor::SmithPredictor;
use crate::{Estimates, Implausible, Measurement};

/// The estimators of an adaptive predictor and their plausible ranges.
#[derive(Clone, Debug)]
struct Estimators {
    delay_gain: DelayGainBank,
    mechanics: MechanicsEstimator,
    bounds: AdaptationParams,
}

impl Estimators {
    /// The first estimate outside its plausible range, if any. The valve's are judged
    /// once the data have taught the bank (`converged`: a few samples after a start, or
    /// of a stalled sensor, prove nothing).
    fn implausible(
        &self,
        dg: &DelayGain,
        mech: &Mechanics,
        nominal: &Derived,
    ) -> Option<Implausible> {
        let b = &self.bounds;
        let inertia = mech.j / nominal.j;
        // The valve's flow at no load: what gain and supply give together (the split
        // between them is weakly determined; a reversed valve drives either negative).
        let flow = dg.gain * dg.supply.max(0.0).sqrt();
        if dg.converged && !(b.flow_gain_min..=b.flow_gain_max).contains(&flow) {
            Some(Implausible::FlowGain(flow))
        } else if dg.converged && !(b.supply_min..=b.supply_max).contains(&dg.supply) {
            Some(Implausible::Supply(dg.supply))
        } else if !(1.0 / b.inertia_ratio_max..=b.inertia_ratio_max).contains(&inertia) {
            Some(Implausible::Inertia(inertia))
        } else {
            None
        }
    }
}

/// A Smith predictor whose dead time and model follow the plant.
#[derive(Clone, Debug)]
pub struct AdaptivePredictor {
    predictor: SmithPredictor,
    estimators: Option<Estimators>,
    period_s: f64,
    /// The estimates in use (the last plausible ones).
    delay_gain: DelayGain,
    mechanics: Mechanics,
    model: Derived,
    implausible: Option<Implausible>,
    /// Periods learnt from, and the model's rebuilds.
    updates: u64,
    generation: u64,
}

/// Periods between rebuilds of the model's coefficients from the estimates.
const MODEL_EVERY: u64 = 8;

impl AdaptivePredictor {
    /// A predictor for the nominal plant `plant` (its `dead_time_s` is the starting
    /// dead time), adapted if `params.adaptation.enabled`.
    pub fn new(params: &ControllerParams, plant: &PlantParams) -> Self {
        let nominal = samples_for(plant.dead_time_s, params.period_s);
        let m = plant.derived();
        let a = &params.adaptation;
        let estimators = a.enabled.then(|| Estimators {
            delay_gain: DelayGainBank::new(m, nominal, params.period_s, a),
            mechanics: MechanicsEstimator::new(m, params.period_s, a),
            bounds: *a,
        });
        let max_delay = estimators
            .as_ref()
            .map_or(nominal, |e| e.delay_gain.delay_range().1);
        let predictor = SmithPredictor::new(
            plant,
            &params.predictor,
            &params.estimator,
            params.period_s,
            params.use_pressure,
            max_delay,
        );
        Self {
            model: *predictor.nominal(),
            predictor,
            estimators,
            period_s: params.period_s,
            delay_gain: DelayGain {
                delay_samples: nominal,
                gain: 1.0,
                supply: 1.0,
                leakage: 1.0,
                stiffness: 1.0,
                converged: false,
                at_limit: false,
                delay_fractional_samples: nominal as f64,
            },
            mechanics: Mechanics {
                j: m.j,
                b: m.b,
                gravity_torque: m.gravity_torque,
                external_torque_nm: 0.0,
            },
            implausible: None,
            updates: 0,
            generation: 0,
        }
    }

    /// Re-seeds the predictor from a measured state at rest (bumpless start). What the
    /// estimators learnt is kept, unless it was implausible (the run ended on a broken
    /// valve, or on data that were not the plant's): then they start over from the
    /// model as configured, so that a fault reset never restarts on a rejected estimate.
    pub fn reset(&mut self, state: PlantState) {
        if let Some(e) = self.estimators.as_mut() {
            if self.implausible.take().is_some() {
                e.delay_gain.forget();
                e.mechanics.forget();
                self.delay_gain = e.delay_gain.estimate();
                self.mechanics = e.mechanics.estimate();
                self.model = *self.predictor.nominal();
                self.predictor.set_model(self.model);
                self.predictor.set_delay(self.delay_gain.delay_samples);
                self.predictor.set_external_torque(0.0);
                self.generation += 1;
            }
            e.delay_gain.restart(state.theta_rad, state.pl_pa);
            e.mechanics.restart(state.theta_rad, state.pl_pa);
        }
        self.predictor.reset(state);
    }

    /// Learns from the measurement, applies converged, plausible estimates, and returns
    /// the delay-compensated state for the law.
    pub fn update(&mut self, y: &Measurement) -> PlantState {
        if let (Some(e), Some(pl)) = (self.estimators.as_mut(), y.pl_pa) {
            e.delay_gain.update(y.theta_rad, pl, y.applied_current_a);
            e.mechanics.update(y.theta_rad, pl);
            let dg = e.delay_gain.estimate();
            let mech = e.mechanics.estimate();
            let nominal = *self.predictor.nominal();
            self.implausible = e.implausible(&dg, &mech, &nominal);
            if self.implausible.is_none() {
                if dg.converged {
                    self.predictor.set_delay(dg.delay_samples);
                    self.delay_gain = dg;
                }
                self.mechanics = mech;
                self.predictor.set_external_torque(mech.external_torque_nm);
                // The coefficients move slowly: rebuilt every few periods.
                self.updates += 1;
                if self.updates.is_multiple_of(MODEL_EVERY) {
                    self.model = nominal
                        .with_flow_scale(self.delay_gain.gain)
                        .with_supply_scale(self.delay_gain.supply)
                        .with_leakage_scale(self.delay_gain.leakage)
                        .with_stiffness_scale(self.delay_gain.stiffness)
                        .with_mechanics(mech.j, mech.b, mech.gravity_torque);
                    self.predictor.set_model(self.model);
                    self.generation += 1;
                }
            }
        }
        self.predictor.update(y)
    }

    /// The model in use (adapted or nominal).
    pub fn model(&self) -> &Derived {
        &self.model
    }

    /// Counts the model's rebuilds: a new value means [`Self::model`] changed.
    pub fn model_generation(&self) -> u64 {
        self.generation
    }

    /// The external torque the model assumes (a push, a constant load), opposing
    /// positive angles, N m.
    pub fn external_torque_nm(&self) -> f64 {
        self.mechanics.external_torque_nm
    }

    /// The estimates in use, and any implausible one.
    pub fn estimates(&self) -> Estimates {
        if self.estimators.is_none() {
            return Estimates::default();
        }
        let m = &self.mechanics;
        Estimates {
            dead_time_s: self.delay_gain.delay_samples as f64 * self.period_s,
            flow_gain_ratio: self.delay_gain.gain,
            supply_pa: self.delay_gain.supply * self.predictor.nominal().ps,
            inertia_kg_m2: m.j,
            damping_nm_s_rad: m.b,
            gravity_torque_nm: m.gravity_torque,
            external_torque_nm: -m.external_torque_nm,
            dead_time_at_limit: self.delay_gain.at_limit,
            implausible: self.implausible,
        }
    }

    /// The plain predictor (for its divergence).
    pub fn predictor(&self) -> &SmithPredictor {
        &self.predictor
    }

    /// The plain predictor, mutably (correction settings).
    pub fn predictor_mut(&mut self) -> &mut SmithPredictor {
        &mut self.predictor
    }
}
