//! The delay-free nonlinear plant (model-notes.md, Eqs. 4-18 corrected) and its RK4
//! integration.

use nalgebra::{SMatrix, SVector};

use crate::params::{Derived, PlantParams};

/// State vector `[theta (rad), omega (rad/s), P_L (Pa), x_v (m)]`.
///
/// The fourth state, the spool opening, is integrated only when the valve lag is
/// modelled; otherwise it is set to `Kv * u` at each tick (Eq. 12).
pub type StateVector = SVector<f64, 4>;

/// The plant's state in named SI quantities.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantState {
    /// Joint angle, rad.
    pub theta_rad: f64,
    /// Joint speed, rad/s.
    pub omega_rad_s: f64,
    /// Load pressure P_L = P1 - eta*P2, Pa.
    pub pl_pa: f64,
    /// Spool opening, m.
    pub xv_m: f64,
}

impl PlantState {
    /// The state as a vector.
    pub fn to_vector(self) -> StateVector {
        StateVector::new(self.theta_rad, self.omega_rad_s, self.pl_pa, self.xv_m)
    }

    /// A state from a vector.
    pub fn from_vector(x: &StateVector) -> Self {
        Self {
            theta_rad: x[0],
            omega_rad_s: x[1],
            pl_pa: x[2],
            xv_m: x[3],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.theta_rad.is_finite()
            && self.omega_rad_s.is_finite()
            && self.pl_pa.is_finite()
            && self.xv_m.is_finite()
    }
}

/// Signed square root with a smooth laminar band: `sign(dp) sqrt(|dp|)` outside
/// `|dp| < band`, and inside it the odd cubic that matches value and slope at the band's
/// edges, so the flow stays C1 and the integration stays non-stiff as P_L -> Ps.
pub fn regularised_sqrt(dp: f64, band: f64) -> f64 {
    let a = dp.abs();
    if a >= band {
        a.sqrt().copysign(dp)
    } else {
        let x = dp / band;
        band.sqrt() * (1.25 * x - 0.25 * x * x * x)
    }
}

/// sin and cos at an angle, for sines near it: sin(a + d) = sin a cos d + cos a sin d
/// with cos d and sin d to their d^4 and d^5 terms.
#[derive(Clone, Copy, Debug)]
struct SinCos {
    theta_rad: f64,
    sin: f64,
    cos: f64,
}

impl SinCos {
    /// How far from the expansion angle [`Self::sin`] is used, rad (a control period's
    /// travel at 10 rad/s; the Taylor terms' error is below 1e-12 here).
    const REACH_RAD: f64 = 0.02;

    fn at(theta_rad: f64) -> Self {
        let (sin, cos) = theta_rad.sin_cos();
        Self {
            theta_rad,
            sin,
            cos,
        }
    }

    /// sin(theta) for theta within [`Self::REACH_RAD`].
    fn sin(&self, theta_rad: f64) -> f64 {
        let d = theta_rad - self.theta_rad;
        let d2 = d * d;
        self.sin * (1.0 - 0.5 * d2 * (1.0 - d2 / 12.0))
            + self.cos * d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0))
    }
}

impl Derived {
    /// Load torque T_L = gravity_torque * sin(theta) + disturbance, N m.
    pub fn load_torque_nm(&self, theta_rad: f64, disturbance_nm: f64) -> f64 {
        self.gravity_torque * theta_rad.sin() + disturbance_nm
    }

    /// Load flow through the valve for spool opening `xv_m` at load pressure `pl_pa`
    /// (Eq. 6), m^3/s.
    pub fn load_flow_m3_s(&self, xv_m: f64, pl_pa: f64) -> f64 {
        let dp = if xv_m >= 0.0 {
            self.ps - pl_pa
        } else {
            self.ps + pl_pa
        };
        self.flow_per_xv * xv_m * regularised_sqrt(dp, self.laminar_band)
    }

    /// Time derivative of the state for valve current `current_a` (already saturated)
    /// and external disturbance torque `disturbance_nm`.
    pub fn derivative(&self, x: &StateVector, current_a: f64, disturbance_nm: f64) -> StateVector {
        self.derivative_at(x, x[0].sin(), current_a, disturbance_nm)
    }

    /// [`Self::derivative`] with sin(theta) given.
    fn derivative_at(
        &self,
        x: &StateVector,
        sin_theta: f64,
        current_a: f64,
        disturbance_nm: f64,
    ) -> StateVector {
        let (omega, pl, xv_state) = (x[1], x[2], x[3]);
        let xv = if self.valve_lag {
            xv_state
        } else {
            self.kv * current_a
        };
        let tl = self.gravity_torque * sin_theta + disturbance_nm;
        let alpha = (self.a1r * pl - self.b * omega - tl) * self.inv_j;
        let ql = self.load_flow_m3_s(xv, pl);
        let pl_dot = self.kh * (-self.a1r * omega - self.ctp * pl - self.cts * self.ps + ql);
        let xv_dot = if self.valve_lag {
            (self.kv * current_a - xv_state) / self.tau_v
        } else {
            0.0
        };
        StateVector::new(omega, alpha, pl_dot, xv_dot)
    }

    /// One classical RK4 step of length `h_s` with the inputs held.
    pub fn rk4_step(
        &self,
        x: &StateVector,
        current_a: f64,
        disturbance_nm: f64,
        h_s: f64,
    ) -> StateVector {
        self.rk4_step_near(x, current_a, disturbance_nm, h_s, &SinCos::at(x[0]))
    }

    /// [`Self::rk4_step`] with sin(theta) from the angle-sum formula with Taylor terms
    /// about `near` (see [`SinCos`]), so that substeps share one evaluation.
    fn rk4_step_near(
        &self,
        x: &StateVector,
        current_a: f64,
        disturbance_nm: f64,
        h_s: f64,
        near: &SinCos,
    ) -> StateVector {
        let stage =
            |y: &StateVector| self.derivative_at(y, near.sin(y[0]), current_a, disturbance_nm);
        let k1 = stage(x);
        let k2 = stage(&(x + k1 * (0.5 * h_s)));
        let k3 = stage(&(x + k2 * (0.5 * h_s)));
        let k4 = stage(&(x + k3 * h_s));
        x + (k1 + (k2 + k3) * 2.0 + k4) * (h_s / 6.0)
    }

    /// Saturates a current command to the valve's limit; NaN maps to zero (fail-safe).
    pub fn saturate_current(&self, current_a: f64) -> f64 {
        if current_a.is_nan() {
            0.0
        } else {
            current_a.clamp(-self.current_limit, self.current_limit)
        }
    }

    /// Jacobian of the delay-free 3-state model (no valve lag) at an equilibrium with
    /// zero spool opening, used for the hydraulic natural frequency check.
    pub fn linearised_at_rest(&self, theta_rad: f64) -> SMatrix<f64, 3, 3> {
        let dtl = self.gravity_torque * theta_rad.cos();
        SMatrix::<f64, 3, 3>::new(
            0.0,
            1.0,
            0.0,
            -dtl / self.j,
            -self.b / self.j,
            self.a1r / self.j,
            0.0,
            -self.kh * self.a1r,
            -self.kh * self.ctp,
        )
    }
}

/// The integrated plant: state, time and the fixed RK4 substep.
#[derive(Clone, Debug)]
pub struct Plant {
    coeffs: Derived,
    x: StateVector,
    rk4_step_s: f64,
}

impl Plant {
    /// A plant at rest at theta = 0 with the given parameters.
    pub fn new(params: &PlantParams) -> Self {
        Self {
            coeffs: params.derived(),
            x: StateVector::zeros(),
            rk4_step_s: params.rk4_step_s,
        }
    }

    /// The coefficients in use.
    pub fn coeffs(&self) -> &Derived {
        &self.coeffs
    }

    /// Replaces the coefficients (an adapted model), keeping the state.
    pub fn set_coeffs(&mut self, coeffs: Derived) {
        self.coeffs = coeffs;
    }

    /// The current state.
    pub fn state(&self) -> PlantState {
        PlantState::from_vector(&self.x)
    }

    /// Replaces the state.
    pub fn set_state(&mut self, s: PlantState) {
        self.x = s.to_vector();
    }

    /// Advances the plant by `dt_s` with the valve current `current_a` (saturated here)
    /// and the disturbance torque `disturbance_nm` held, in equal RK4 substeps no longer
    /// than the configured substep. Allocates nothing.
    pub fn advance(&mut self, current_a: f64, disturbance_nm: f64, dt_s: f64) {
        let u = self.coeffs.saturate_current(current_a);
        if !self.coeffs.valve_lag {
            self.x[3] = self.coeffs.kv * u;
        }
        let n = (dt_s / self.rk4_step_s).ceil().max(1.0);
        let h = dt_s / n;
        let mut near = SinCos::at(self.x[0]);
        for _ in 0..n as u32 {
            if (self.x[0] - near.theta_rad).abs() > SinCos::REACH_RAD {
                near = SinCos::at(self.x[0]);
            }
            self.x = self
                .coeffs
                .rk4_step_near(&self.x, u, disturbance_nm, h, &near);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant() -> Plant {
        Plant::new(&PlantParams::default())
    }

    #[test]
    fn sines_near_an_angle_match_the_library_within_reach() {
        for &a in &[-1.2, 0.0, 0.3, 2.0] {
            let near = SinCos::at(a);
            for k in -10..=10 {
                let theta = a + SinCos::REACH_RAD * f64::from(k) / 10.0;
                assert!((near.sin(theta) - theta.sin()).abs() < 1e-12, "{a} {theta}");
            }
        }
    }

    #[test]
    fn regularised_sqrt_is_continuous_and_odd() {
        let band = 0.2e6;
        for &dp in &[band, band * (1.0 - 1e-12), -band, 1.0, -1.0, 5e6, -5e6] {
            let v = regularised_sqrt(dp, band);
            assert!((v + regularised_sqrt(-dp, band)).abs() < 1e-9);
        }
        let edge_in = regularised_sqrt(band * (1.0 - 1e-9), band);
        let edge_out = regularised_sqrt(band * (1.0 + 1e-9), band);
        assert!((edge_in - edge_out).abs() < 1e-3);
        // Slope continuity at the edge.
        let e = 1.0;
        let slope_in = (regularised_sqrt(band, band) - regularised_sqrt(band - e, band)) / e;
        let slope_out = (regularised_sqrt(band + e, band) - regularised_sqrt(band, band)) / e;
        assert!((slope_in - slope_out).abs() / slope_out < 1e-3);
    }

    #[test]
    fn at_rest_without_current_or_load_it_stays_at_rest() {
        let mut p = plant();
        for _ in 0..2000 {
            p.advance(0.0, 0.0, 1e-3);
        }
        assert_eq!(p.state(), PlantState::default());
    }

    #[test]
    fn constant_current_drives_speed_to_the_orifice_limited_value() {
        let params = PlantParams {
            gravity_torque: 0.0,
            ..PlantParams::default()
        };
        let mut p = Plant::new(&params);
        let u = 0.5 * params.rated_current;
        for _ in 0..3000 {
            p.advance(u, 0.0, 1e-3);
        }
        let s = p.state();
        // Steady state: A1R*P_L = B*w and kh(-A1R w - Ctp P_L + Q_L) = 0 with
        // Q_L = flow_gain*u*sqrt(Ps - P_L). Solve by fixed point.
        let d = params.derived();
        let mut w = 0.0;
        for _ in 0..100 {
            let pl = d.b * w / d.a1r;
            w = (d.flow_gain * u * (d.ps - pl).sqrt() - d.ctp * pl) / d.a1r;
        }
        assert!(
            (s.omega_rad_s - w).abs() / w < 1e-6,
            "{} vs {w}",
            s.omega_rad_s
        );
        // Close to half the no-load speed, a little less because of damping.
        let half = 0.5 * d.no_load_speed_rad_s(params.rated_current);
        assert!(
            s.omega_rad_s < half && s.omega_rad_s > 0.9 * half,
            "{}",
            s.omega_rad_s
        );
    }

    #[test]
    fn current_saturates_and_nan_is_zero() {
        let d = PlantParams::default().derived();
        assert_eq!(d.saturate_current(1.0), d.current_limit);
        assert_eq!(d.saturate_current(-1.0), -d.current_limit);
        assert_eq!(d.saturate_current(f64::NAN), 0.0);
    }

    #[test]
    fn linearisation_gives_the_hydraulic_natural_frequency() {
        let params = PlantParams {
            gravity_torque: 0.0,
            ..PlantParams::default()
        };
        let d = params.derived();
        let a = d.linearised_at_rest(0.0);
        let eig = a.complex_eigenvalues();
        let osc = eig.iter().find(|e| e.im > 1.0).copied().unwrap();
        // Nominal figures: ~ -11.8 +/- 113.7j (damping from B/J and leakage).
        assert!((osc.im - 113.7).abs() < 1.0, "{osc}");
        assert!((osc.re + 11.8).abs() < 0.3, "{osc}");
        let wn = (osc.re * osc.re + osc.im * osc.im).sqrt();
        assert!((wn - d.hydraulic_natural_frequency_rad_s()).abs() / wn < 0.02);
    }

    #[test]
    fn an_rk4_step_matches_the_one_with_sin_evaluated_at_every_stage() {
        let d = PlantParams::default().derived();
        let x = StateVector::new(0.7, 4.0, 2.0e6, 0.0);
        let exact = {
            let h = 1e-3;
            let f = |y: &StateVector| d.derivative(y, 0.006, 3.0);
            let k1 = f(&x);
            let k2 = f(&(x + k1 * (0.5 * h)));
            let k3 = f(&(x + k2 * (0.5 * h)));
            let k4 = f(&(x + k3 * h));
            x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
        };
        let fast = d.rk4_step(&x, 0.006, 3.0, 1e-3);
        for i in 0..3 {
            assert!(
                ((fast[i] - exact[i]) / exact[i]).abs() < 1e-12,
                "{i}: {fast} {exact}"
            );
        }
    }

    #[test]
    fn valve_lag_state_follows_the_current() {
        let params = PlantParams {
            valve_lag: true,
            gravity_torque: 0.0,
            ..PlantParams::default()
        };
        let mut p = Plant::new(&params);
        let u = 0.005;
        p.advance(u, 0.0, params.tau_v);
        let xv = p.state().xv_m;
        let target = params.Kv * u;
        // One time constant: 1 - 1/e of the way.
        assert!((xv / target - (1.0 - (-1.0f64).exp())).abs() < 1e-4, "{xv}");
    }
}
