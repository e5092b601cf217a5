//! The second stage of the bank: leakage and compliance (1/kh: volume over bulk
//! modulus), fitted on what the selected dead time's flow estimate leaves unexplained.
//!
//! Within one candidate, leakage and a dead-time error look alike on a sine (both move
//! the flow's phase), so they are not estimated per candidate. Once the bank has chosen
//! a dead time, the least squares here explain the rest of the pressure equation with
//! the leakage flow, the compressibility flow and, as a nuisance term with a loose
//! prior, the flow's change with the dead time: where the motion cannot tell leakage
//! from a dead-time error (a single sine), the dead-time term takes it, so the leakage
//! estimate never absorbs a dead-time error. The bank then uses the corrected equation
//! for every candidate.

use nalgebra::{Matrix3, Vector3};

use crate::params::AdaptationParams;

/// Relative changes of leakage and compliance, by least squares with stabilised
/// forgetting towards zero (the model's values).
#[derive(Clone, Copy, Debug)]
pub struct Hydraulics {
    /// Information matrix and vector.
    info: Matrix3<f64>,
    info_y: Vector3<f64>,
    prior: Matrix3<f64>,
    /// Relative change of the compliance and of the leakage, and the dead-time
    /// correction (samples).
    x: Vector3<f64>,
    forgetting: f64,
    steps: usize,
}

/// Steps between solutions of the normal equations.
const SOLVE_EVERY: usize = 8;

/// Prior standard deviation of the dead-time nuisance term, samples (loose: it must
/// take whatever leakage and dead time cannot be told apart).
const DEAD_TIME_PRIOR_STD_SAMPLES: f64 = 3.0;

impl Hydraulics {
    /// At the model's values, with the prior spreads of `params`.
    pub fn new(params: &AdaptationParams) -> Self {
        let inv_sq = |s: f64| 1.0 / (s * s);
        let prior = Matrix3::from_diagonal(&Vector3::new(
            inv_sq(params.compliance_prior_std),
            inv_sq(params.leakage_prior_std),
            inv_sq(DEAD_TIME_PRIOR_STD_SAMPLES),
        ));
        Self {
            info: prior,
            info_y: Vector3::zeros(),
            prior,
            x: Vector3::zeros(),
            forgetting: params.forgetting,
            steps: 0,
        }
    }

    /// Back to the model's values (the prior).
    pub fn forget(&mut self) {
        self.info = self.prior;
        self.info_y = Vector3::zeros();
        self.x = Vector3::zeros();
        self.steps = 0;
    }

    /// The compliance (1/kh) relative to the model's.
    pub fn compliance(&self) -> f64 {
        1.0 + self.x[0]
    }

    /// The leakage relative to the model's.
    pub fn leakage(&self) -> f64 {
        1.0 + self.x[1]
    }

    /// What the corrections add to the pressure equation's left side, given its
    /// compressibility term `q` and leakage term `p` (rad/s, as the bank's terms).
    pub fn correction(&self, q: f64, p: f64) -> f64 {
        self.x[0] * q + self.x[1] * p
    }

    /// One least-squares step on the selected candidate's residual `residual` (flow
    /// minus the corrected left side, rad/s) with the terms `q` and `p` and the flow's
    /// change per sample of dead time `r`.
    pub fn learn(&mut self, residual: f64, q: f64, p: f64, r: f64) {
        let lambda = self.forgetting;
        // The residual is what the present corrections leave: fit the whole.
        let target = residual + self.correction(q, p) + self.x[2] * r;
        let phi = Vector3::new(q, p, r);
        self.info = self.info * lambda + self.prior * (1.0 - lambda) + phi * phi.transpose();
        self.info_y = self.info_y * lambda + phi * target;
        self.steps += 1;
        // Slow estimates: solving every few steps is enough.
        if self.steps.is_multiple_of(SOLVE_EVERY)
            && let Some(ch) = self.info.cholesky()
        {
            self.x = ch.solve(&self.info_y);
        }
    }
}
