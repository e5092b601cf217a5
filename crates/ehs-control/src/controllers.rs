//! The three controllers behind the [`Controller`] trait.

use ehs_model::{PlantParams, PlantState};
use ehs_trajectory::RefSample;

use crate::adaptive::AdaptivePredictor;
use crate::estimator::KalmanEstimator;
use crate::params::{ControllerKind, ControllerParams, PidGains};
use crate::smc::SlidingModeLaw;
use crate::{Controller, Estimates, Measurement};

/// Builds the controller `params.kind` for the nominal plant `plant` (whose
/// `dead_time_s` the predictor compensates). Allocates once, here.
pub fn build(params: &ControllerParams, plant: &PlantParams) -> Box<dyn Controller> {
    match params.kind {
        ControllerKind::Smc => Box::new(Smc::new(params, plant)),
        ControllerKind::SmcSp => Box::new(SmcSp::new(params, plant)),
        ControllerKind::PidSp => Box::new(PidSp::new(params, plant)),
    }
}

/// Sliding mode control on the measured angle, the estimated speed and the measured (or
/// estimated) load pressure: no delay compensation.
#[derive(Clone, Debug)]
pub struct Smc {
    law: SlidingModeLaw,
    kf: KalmanEstimator,
    use_pressure: bool,
    used: PlantState,
}

impl Smc {
    /// An SMC for the nominal plant.
    pub fn new(params: &ControllerParams, plant: &PlantParams) -> Self {
        Self {
            law: SlidingModeLaw::new(plant.derived(), params.smc),
            kf: KalmanEstimator::new(&params.estimator, params.period_s),
            use_pressure: params.use_pressure,
            used: PlantState::default(),
        }
    }
}

impl Controller for Smc {
    fn step(&mut self, y: &Measurement, r: &RefSample) -> f64 {
        let k = self.kf.update(y.theta_rad);
        let pl = match (self.use_pressure, y.pl_pa) {
            (true, Some(pl)) => pl,
            _ => self
                .law
                .pressure_for(y.theta_rad, k.omega_rad_s, k.alpha_rad_s2),
        };
        self.used = PlantState {
            theta_rad: y.theta_rad,
            omega_rad_s: k.omega_rad_s,
            pl_pa: pl,
            xv_m: 0.0,
        };
        self.law.evaluate(&self.used, r).current_a
    }

    fn reset(&mut self, y: &Measurement) {
        self.kf.reset(y.theta_rad);
    }

    fn state_used(&self) -> PlantState {
        self.used
    }

    fn retune(&mut self, params: &ControllerParams) {
        self.law.set_gains(params.smc);
    }

    fn name(&self) -> &'static str {
        ControllerKind::Smc.name()
    }
}

/// The measured state at rest for re-seeding a predictor: angle and pressure measured,
/// speed zero; without a pressure reading, the pressure that holds the load.
fn rest_state(law: &SlidingModeLaw, y: &Measurement, use_pressure: bool) -> PlantState {
    let pl = match (use_pressure, y.pl_pa) {
        (true, Some(pl)) => pl,
        _ => law.pressure_for(y.theta_rad, 0.0, 0.0),
    };
    PlantState {
        theta_rad: y.theta_rad,
        omega_rad_s: 0.0,
        pl_pa: pl,
        xv_m: 0.0,
    }
}

/// Sliding mode control on the Smith-predicted state: the paper's SMC-SP.
#[derive(Clone, Debug)]
pub struct SmcSp {
    law: SlidingModeLaw,
    predictor: AdaptivePredictor,
    /// The predictor's model generation the law has.
    model_generation: u64,
    use_pressure: bool,
    used: PlantState,
}

impl SmcSp {
    /// An SMC-SP for the nominal plant.
    pub fn new(params: &ControllerParams, plant: &PlantParams) -> Self {
        Self {
            law: SlidingModeLaw::new(plant.derived(), params.smc),
            predictor: AdaptivePredictor::new(params, plant),
            model_generation: 0,
            use_pressure: params.use_pressure,
            used: PlantState::default(),
        }
    }

    /// The predictor (for inspection).
    pub fn predictor(&self) -> &AdaptivePredictor {
        &self.predictor
    }
}

impl Controller for SmcSp {
    fn step(&mut self, y: &Measurement, r: &RefSample) -> f64 {
        self.used = self.predictor.update(y);
        if self.predictor.model_generation() != self.model_generation {
            self.model_generation = self.predictor.model_generation();
            self.law.set_model(self.predictor.model());
        }
        self.law
            .set_external_torque(self.predictor.external_torque_nm());
        self.law.evaluate(&self.used, r).current_a
    }

    fn reset(&mut self, y: &Measurement) {
        self.predictor
            .reset(rest_state(&self.law, y, self.use_pressure));
    }

    fn state_used(&self) -> PlantState {
        self.used
    }

    fn divergence(&self) -> PlantState {
        self.predictor.predictor().divergence()
    }

    fn estimates(&self) -> Estimates {
        self.predictor.estimates()
    }

    fn retune(&mut self, params: &ControllerParams) {
        self.law.set_gains(params.smc);
        self.predictor.predictor_mut().set_filter(&params.predictor);
    }

    fn name(&self) -> &'static str {
        ControllerKind::SmcSp.name()
    }
}

/// PID with velocity feed-forward on the Smith-predicted state: the baseline an
/// industrial user would otherwise pick.
#[derive(Clone, Debug)]
pub struct PidSp {
    gains: PidGains,
    law: SlidingModeLaw,
    predictor: AdaptivePredictor,
    integral_a: f64,
    period_s: f64,
    current_limit_a: f64,
    use_pressure: bool,
    used: PlantState,
}

impl PidSp {
    /// A PID-SP for the nominal plant.
    pub fn new(params: &ControllerParams, plant: &PlantParams) -> Self {
        Self {
            gains: params.pid,
            law: SlidingModeLaw::new(plant.derived(), params.smc),
            predictor: AdaptivePredictor::new(params, plant),
            integral_a: 0.0,
            period_s: params.period_s,
            current_limit_a: plant.current_limit,
            use_pressure: params.use_pressure,
            used: PlantState::default(),
        }
    }
}

impl Controller for PidSp {
    fn step(&mut self, y: &Measurement, r: &RefSample) -> f64 {
        self.used = self.predictor.update(y);
        let g = &self.gains;
        let e = r.pos_rad - self.used.theta_rad;
        let e_dot = r.vel_rad_s - self.used.omega_rad_s;
        self.integral_a = (self.integral_a + g.ki_a_per_rad_s * e * self.period_s)
            .clamp(-g.integral_limit_a, g.integral_limit_a);
        let u = g.kp_a_per_rad * e
            + self.integral_a
            + g.kd_a_s_per_rad * e_dot
            + g.kff_a_s_per_rad * r.vel_rad_s;
        if u.is_nan() {
            0.0
        } else {
            u.clamp(-self.current_limit_a, self.current_limit_a)
        }
    }

    fn reset(&mut self, y: &Measurement) {
        self.integral_a = 0.0;
        self.predictor
            .reset(rest_state(&self.law, y, self.use_pressure));
    }

    fn state_used(&self) -> PlantState {
        self.used
    }

    fn divergence(&self) -> PlantState {
        self.predictor.predictor().divergence()
    }

    fn estimates(&self) -> Estimates {
        self.predictor.estimates()
    }

    fn retune(&mut self, params: &ControllerParams) {
        self.gains = params.pid;
        self.predictor.predictor_mut().set_filter(&params.predictor);
    }

    fn name(&self) -> &'static str {
        ControllerKind::PidSp.name()
    }
}
