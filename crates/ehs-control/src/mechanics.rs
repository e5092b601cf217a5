//! Online estimate of the joint's mechanics from the delayed measurements: inertia,
//! damping, gravity and a constant external torque, by least squares on the mechanical
//! equation. Angle and load pressure are measured at the same instant, so the estimate
//! needs no knowledge of the dead time.
//!
//! The equation `J*theta_dd = A1R*P_L - B*theta_dot - g*sin(theta) - T_ext` is filtered
//! by a triangular kernel of `2w` samples (two moving sums): the kernel's second
//! difference of the angle stands for the acceleration and its first difference for the
//! speed, so nothing is differentiated. With the model's values `a0 = A1R/J`, `b0 = B/J`,
//! `c0 = g/J` the unknowns are relative, `x = [alpha, beta, gamma, tau]`:
//!
//! ```text
//! theta_dd = alpha*a0*P_L - beta*b0*theta_dot - gamma*c0*sin(theta) - tau/J
//! ```
//!
//! so J = J/alpha, B = beta/alpha * B, g = gamma/alpha * g, T_ext = tau/alpha. The
//! least squares forget old data towards the model's values (stabilised forgetting), so
//! directions the motion does not excite stay at the model's values instead of drifting;
//! while the joint barely moves nothing is learnt at all.

use ehs_model::Derived;
use nalgebra::{Matrix4, Vector4};

use crate::params::AdaptationParams;

/// A ring of the last `len` values with their running sum.
#[derive(Clone, Debug)]
struct MovingSum {
    buf: Box<[f64]>,
    head: usize,
    sum: f64,
}

impl MovingSum {
    fn new(len: usize) -> Self {
        Self {
            buf: vec![0.0; len.max(1)].into_boxed_slice(),
            head: 0,
            sum: 0.0,
        }
    }

    /// Adds `x`, drops the oldest value; returns the sum of the last `len` values.
    fn push(&mut self, x: f64) -> f64 {
        self.head = (self.head + 1) % self.buf.len();
        let old = std::mem::replace(&mut self.buf[self.head], x);
        self.sum += x - old;
        self.sum
    }

    /// The value pushed `age` pushes ago (0: the newest; at most `len - 1`).
    fn ago(&self, age: usize) -> f64 {
        let n = self.buf.len();
        self.buf[(self.head + n - age % n) % n]
    }

    fn fill(&mut self, x: f64) {
        self.buf.fill(x);
        self.sum = x * self.buf.len() as f64;
    }

    /// Recomputes the running sum exactly (rounding drift of the updates).
    fn resum(&mut self) {
        self.sum = self.buf.iter().sum();
    }
}

/// A triangular filter of length `2w - 1`, peak `w`, as two moving sums.
#[derive(Clone, Debug)]
struct Triangle {
    inner: MovingSum,
    outer: MovingSum,
}

impl Triangle {
    fn new(w: usize) -> Self {
        Self {
            inner: MovingSum::new(w),
            outer: MovingSum::new(w),
        }
    }

    fn push(&mut self, x: f64) -> f64 {
        let s = self.inner.push(x);
        self.outer.push(s)
    }

    fn fill(&mut self, x: f64) {
        self.inner.fill(x);
        self.outer.fill(self.inner.sum);
    }

    fn resum(&mut self) {
        self.inner.resum();
        self.outer.resum();
    }
}

/// The mechanics relative to the model's (1, 1, 1, 0 N m: as configured).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mechanics {
    /// Inertia, kg m^2.
    pub j: f64,
    /// Damping, N m s/rad.
    pub b: f64,
    /// Gravity torque amplitude, N m.
    pub gravity_torque: f64,
    /// Constant external torque opposing positive angles, N m.
    pub external_torque_nm: f64,
}

/// Least squares on the filtered mechanical equation.
#[derive(Clone, Debug)]
pub struct MechanicsEstimator {
    m: Derived,
    w: usize,
    period_s: f64,
    /// Angle over the last 2w+1 samples (second difference, trapezoid ends).
    theta: MovingSum,
    /// Moving sum of the angle over w samples, and its last w+1 values.
    theta_w: MovingSum,
    theta_w_hist: MovingSum,
    /// Triangular filters of the load pressure and sin(theta), fed one sample late.
    pl: Triangle,
    sin_theta: Triangle,
    last_pl: f64,
    last_theta: f64,
    /// Information matrix and vector of the relative unknowns.
    info: Matrix4<f64>,
    info_y: Vector4<f64>,
    prior: Matrix4<f64>,
    prior_x: Vector4<f64>,
    x: Vector4<f64>,
    /// Forgetting per equation learnt (over `LEARN_EVERY` periods).
    forgetting_per_step: f64,
    min_speed_rad_s: f64,
    seen: usize,
    /// Mean square of the residual, (rad/s^2)^2, and its filter gains.
    residual_sq: f64,
    residual_fall_gain: f64,
    residual_rise_gain: f64,
    /// External torque the slow estimates do not explain (a push), opposing positive
    /// angles, N m, and its filter gain.
    push_nm: f64,
    push_gain: f64,
}

/// Periods between solutions of the normal equations.
const SOLVE_EVERY: usize = 8;
/// Periods between the equations learnt from.
const LEARN_EVERY: usize = 2;
/// Residuals beyond this many standard deviations do not teach the slow estimates.
const OUTLIER_SIGMAS: f64 = 4.0;
/// Smallest residual standard deviation assumed, rad/s^2.
const RESIDUAL_FLOOR_RAD_S2: f64 = 0.05;
/// Time constants of the residual's mean square falling and rising, s.
const RESIDUAL_FALL_S: f64 = 0.2;
const RESIDUAL_RISE_S: f64 = 5.0;
/// Residual standard deviation assumed at the start, rad/s^2 (large: a wrong model is
/// learnt from, not rejected).
const RESIDUAL_START_RAD_S2: f64 = 5.0;

/// Relative unknowns of the model as configured.
const NOMINAL: [f64; 4] = [1.0, 1.0, 1.0, 0.0];

impl MechanicsEstimator {
    /// An estimator for the model `m` at period `period_s`.
    pub fn new(m: Derived, period_s: f64, params: &AdaptationParams) -> Self {
        let w = params.mechanics_window_samples.max(2);
        let s = params.mechanics_prior_std;
        let prior = Matrix4::from_diagonal(&Vector4::new(
            1.0 / (s[0] * s[0]),
            1.0 / (s[1] * s[1]),
            1.0 / (s[2] * s[2]),
            1.0 / (s[3] * s[3]),
        ));
        let prior_x = Vector4::from(NOMINAL);
        Self {
            m,
            w,
            period_s,
            theta: MovingSum::new(2 * w + 1),
            theta_w: MovingSum::new(w),
            theta_w_hist: MovingSum::new(w + 1),
            pl: Triangle::new(w),
            sin_theta: Triangle::new(w),
            last_pl: 0.0,
            last_theta: 0.0,
            info: prior,
            info_y: prior * prior_x,
            prior,
            prior_x,
            x: prior_x,
            forgetting_per_step: params.forgetting.powi(LEARN_EVERY as i32),
            min_speed_rad_s: params.min_excitation,
            seen: 0,
            residual_sq: RESIDUAL_START_RAD_S2 * RESIDUAL_START_RAD_S2,
            residual_fall_gain: 1.0 - (-period_s / RESIDUAL_FALL_S).exp(),
            residual_rise_gain: 1.0 - (-period_s / RESIDUAL_RISE_S).exp(),
            push_nm: 0.0,
            push_gain: 1.0
                - (-2.0 * std::f64::consts::PI * params.push_observer_hz * period_s).exp(),
        }
    }

    /// Refills the filters from a joint at rest (a new start); what was learnt stays.
    pub fn restart(&mut self, theta_rad: f64, pl_pa: f64) {
        let w = self.w as f64;
        self.theta.fill(theta_rad);
        self.theta_w.fill(theta_rad);
        self.theta_w_hist.fill(theta_rad * w);
        self.pl.fill(pl_pa);
        self.sin_theta.fill(theta_rad.sin());
        self.last_pl = pl_pa;
        self.last_theta = theta_rad;
        self.seen = 0;
        self.push_nm = 0.0;
    }

    /// Back to the prior (the model as configured), in place; the filters are refilled
    /// by [`Self::restart`].
    pub fn forget(&mut self) {
        self.info = self.prior;
        self.info_y = self.prior * self.prior_x;
        self.x = self.prior_x;
        self.residual_sq = RESIDUAL_START_RAD_S2 * RESIDUAL_START_RAD_S2;
        self.push_nm = 0.0;
    }

    /// The estimated mechanics.
    pub fn estimate(&self) -> Mechanics {
        let [alpha, beta, gamma, tau] = [self.x[0], self.x[1], self.x[2], self.x[3]];
        let alpha = alpha.max(1e-3);
        Mechanics {
            j: self.m.j / alpha,
            b: self.m.b * beta / alpha,
            gravity_torque: self.m.gravity_torque * gamma / alpha,
            external_torque_nm: tau / alpha + self.push_nm,
        }
    }

    /// Feeds one measurement (delayed angle rad, load pressure Pa).
    pub fn update(&mut self, theta_rad: f64, pl_pa: f64) {
        let (w, t) = (self.w, self.period_s);
        // One sample late, so that the triangles peak at the centre of the second
        // difference: weights w - |j - (k - w)| over j in k-2w+1 ..= k-1.
        let pl_tri = self.pl.push(self.last_pl);
        let sin_tri = self.sin_theta.push(self.last_theta.sin());
        self.last_pl = pl_pa;
        self.last_theta = theta_rad;
        self.theta.push(theta_rad);
        let sum_w = self.theta_w.push(theta_rad);
        self.theta_w_hist.push(sum_w);
        self.seen += 1;
        if self.seen.is_multiple_of(4096) {
            self.theta_w.resum();
            self.pl.resum();
            self.sin_theta.resum();
        }
        if self.seen <= 2 * w + 1 {
            return;
        }
        let th = |age: usize| self.theta.ago(age);
        let norm = (w * w) as f64;
        let acc = (th(0) - 2.0 * th(w) + th(2 * w)) / (norm * t * t);
        // The kernel's integral of the speed: the trapezoid difference of the angle's
        // integrals over the two halves.
        let speed = (self.theta_w_hist.ago(0) - self.theta_w_hist.ago(w) - 0.5 * th(0) + th(w)
            - 0.5 * th(2 * w))
            / (norm * t);
        let m = &self.m;
        let phi = Vector4::new(
            m.phi2() * pl_tri / norm,
            -m.phi1() * speed,
            -m.gravity_torque / m.j * sin_tri / norm,
            -1.0 / m.j,
        );
        // What the learnt model does not explain is an external torque now (a push):
        // tracked fast, and kept out of the slow estimates.
        let e = acc - phi.dot(&self.x);
        let inertia = m.j / self.x[0].max(1e-3);
        self.push_nm += self.push_gain * (-e * inertia - self.push_nm);
        // The residual's scale falls fast (a model that has converged) and rises slowly
        // (a push does not widen the band it is rejected by).
        let bound = OUTLIER_SIGMAS * self.residual_sq.sqrt();
        let sq = e.abs().min(bound).powi(2);
        let gain = if sq < self.residual_sq {
            self.residual_fall_gain
        } else {
            self.residual_rise_gain
        };
        self.residual_sq += gain * (sq - self.residual_sq);
        self.residual_sq = self
            .residual_sq
            .max(RESIDUAL_FLOOR_RAD_S2 * RESIDUAL_FLOOR_RAD_S2);
        // The kernel spans 2w samples: consecutive equations overlap almost wholly, so
        // every other one is enough for the slow estimates.
        if speed.abs() < self.min_speed_rad_s
            || e.abs() > bound
            || !self.seen.is_multiple_of(LEARN_EVERY)
        {
            return;
        }
        let lambda = self.forgetting_per_step;
        self.info = self.info * lambda + self.prior * (1.0 - lambda) + phi * phi.transpose();
        self.info_y = self.info_y * lambda + self.prior * self.prior_x * (1.0 - lambda) + phi * acc;
        // The estimate moves slowly: solving every few periods is enough.
        if self.seen.is_multiple_of(SOLVE_EVERY)
            && let Some(ch) = self.info.cholesky()
        {
            self.x = ch.solve(&self.info_y);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_model::{Plant, PlantParams, PlantState};

    /// Drives `plant` with a 1 Hz current (and a push of `push_nm` from 2 s to 2.2 s),
    /// feeding the estimator for `model` the plant's angle and pressure.
    fn run(
        plant: &PlantParams,
        model: &PlantParams,
        push_nm: f64,
        seconds: f64,
    ) -> MechanicsEstimator {
        let period = 1e-3;
        let mut p = Plant::new(plant);
        let pl0 = 0.0;
        p.set_state(PlantState {
            pl_pa: pl0,
            ..PlantState::default()
        });
        let mut est =
            MechanicsEstimator::new(model.derived(), period, &AdaptationParams::default());
        est.restart(0.0, pl0);
        for k in 0..(seconds / period) as usize {
            let t = k as f64 * period;
            let s = p.state();
            est.update(s.theta_rad, s.pl_pa);
            let u = 0.004 * (2.0 * std::f64::consts::PI * t).cos() - 0.02 * s.theta_rad;
            let d = if (2.0..2.2).contains(&t) {
                -push_nm
            } else {
                0.0
            };
            p.advance(u, d, period);
        }
        est
    }

    fn relative(e: &Mechanics, p: &PlantParams) -> [f64; 3] {
        [e.j / p.J, e.b / p.B, e.gravity_torque / p.gravity_torque]
    }

    #[test]
    fn recovers_inertia_damping_and_gravity() {
        let model = PlantParams::default();
        let plant = PlantParams {
            J: 1.2,
            B: 7.5,
            gravity_torque: 28.2,
            ..model.clone()
        };
        let e = run(&plant, &model, 0.0, 4.0).estimate();
        for (got, want) in relative(&e, &plant).iter().zip([1.0; 3]) {
            assert!((got - want).abs() < 0.01, "{e:?}");
        }
        assert!(e.external_torque_nm.abs() < 0.5, "{e:?}");
    }

    #[test]
    fn a_push_is_tracked_as_an_external_torque_and_leaves_the_mechanics_alone() {
        let p = PlantParams::default();
        let mut est = run(&p, &p, 20.0, 2.15);
        let during = est.estimate();
        // Pushed towards positive angles: a torque that opposes negative ones.
        assert!((during.external_torque_nm + 20.0).abs() < 2.0, "{during:?}");
        for r in relative(&during, &p) {
            assert!((r - 1.0).abs() < 0.01, "{during:?}");
        }
        est = run(&p, &p, 20.0, 3.0);
        let after = est.estimate();
        assert!(after.external_torque_nm.abs() < 0.5, "{after:?}");
        for r in relative(&after, &p) {
            assert!((r - 1.0).abs() < 0.01, "{after:?}");
        }
    }

    #[test]
    fn learns_nothing_while_the_joint_holds_still() {
        let p = PlantParams::default();
        let mut est = MechanicsEstimator::new(p.derived(), 1e-3, &AdaptationParams::default());
        est.restart(0.2, 4.0e5);
        let before = est.estimate();
        for _ in 0..5000 {
            // At rest with a pressure that the model does not expect: no motion, nothing
            // learnt about inertia or damping.
            est.update(0.2, 4.0e5);
        }
        let after = est.estimate();
        assert_eq!(before.j, after.j);
        assert_eq!(before.b, after.b);
    }
}
