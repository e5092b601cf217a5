//! The sliding mode law (paper Eqs. 21-28, corrected as in docs/model.md).

use ehs_model::{Derived, PlantState};
use ehs_trajectory::RefSample;

use crate::params::SmcGains;

/// sat(x) = clamp(x, -1, 1), with a zero-width layer meaning sgn(x).
fn switching(s: f64, phi: f64) -> f64 {
    if phi > 0.0 {
        (s / phi).clamp(-1.0, 1.0)
    } else if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// What one evaluation of the law produced, for telemetry and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LawOutput {
    /// Valve current after saturation, A.
    pub current_a: f64,
    /// Sliding variable S, rad/s^2.
    pub surface: f64,
    /// The virtual input u0 before the square-root division (Eq. 18).
    pub u0: f64,
}

/// The sliding mode law on a nominal model.
#[derive(Clone, Copy, Debug)]
pub struct SlidingModeLaw {
    m: Derived,
    /// External torque assumed, opposing positive angles, N m.
    external_torque_nm: f64,
    gains: SmcGains,
    /// (phi2 H)^-1, precomputed.
    inv_phi2_h: f64,
}

impl SlidingModeLaw {
    /// The law for nominal coefficients `model` and `gains`.
    pub fn new(model: Derived, gains: SmcGains) -> Self {
        Self {
            m: model,
            external_torque_nm: 0.0,
            gains,
            inv_phi2_h: 1.0 / (model.phi2() * model.h()),
        }
    }

    /// Replaces the model's coefficients (online estimates).
    pub fn set_model(&mut self, coeffs: &Derived) {
        self.m = *coeffs;
        self.inv_phi2_h = 1.0 / (self.m.phi2() * self.m.h());
    }

    /// Sets the external torque the law assumes, N m (opposing positive angles).
    pub fn set_external_torque(&mut self, torque_nm: f64) {
        self.external_torque_nm = torque_nm;
    }

    /// Replaces the gains (takes effect on the next evaluation).
    pub fn set_gains(&mut self, gains: SmcGains) {
        self.gains = gains;
    }

    /// The gains in use.
    pub fn gains(&self) -> SmcGains {
        self.gains
    }

    /// The load pressure that produces acceleration `alpha_rad_s2` at angle `theta_rad`
    /// and speed `omega_rad_s` in the nominal model (P_L from the mechanical equation),
    /// Pa: the estimate used where no pressure sensor is read.
    pub fn pressure_for(&self, theta_rad: f64, omega_rad_s: f64, alpha_rad_s2: f64) -> f64 {
        let m = &self.m;
        (m.j * alpha_rad_s2
            + m.b * omega_rad_s
            + m.load_torque_nm(theta_rad, self.external_torque_nm))
            / m.a1r
    }

    /// Evaluates the law for state `x` (theta, omega, P_L; the spool state is ignored)
    /// and reference `r`.
    pub fn evaluate(&self, x: &PlantState, r: &RefSample) -> LawOutput {
        let m = &self.m;
        let g = &self.gains;
        let (x1, x2, x3) = (x.theta_rad, x.omega_rad_s, x.pl_pa);
        let (phi1, phi2, psi1, psi2) = (m.phi1(), m.phi2(), m.psi1(), m.psi2());
        let tl = m.load_torque_nm(x1, self.external_torque_nm);
        let tl_dot = m.gravity_torque * x1.cos() * x2;
        let x2_dot = -phi1 * x2 + phi2 * x3 - tl / m.j;

        let e = x1 - r.pos_rad;
        let e1 = x2 - r.vel_rad_s;
        let e2 = x2_dot - r.acc_rad_s2;
        let surface = e2 + g.lambda2 * e1 + g.lambda1 * e;

        let drift = (phi1 * phi1 - phi2 * psi1) * x2 - (phi1 * phi2 + phi2 * psi2) * x3
            + phi1 * tl / m.j
            - phi2 * m.kh * m.cts * m.ps
            - tl_dot / m.j;
        let u0 = (r.jerk_rad_s3
            - drift
            - g.lambda2 * e2
            - g.lambda1 * e1
            - g.K * switching(surface, g.phi))
            * self.inv_phi2_h;
        // Eq. 18: u = u0 / sqrt(Ps - sgn(u0) P_L), kept away from zero by the laminar band.
        let dp = if u0 >= 0.0 { m.ps - x3 } else { m.ps + x3 };
        let u = u0 / dp.max(m.laminar_band).sqrt();
        LawOutput {
            current_a: m.saturate_current(u),
            surface,
            u0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_model::PlantParams;

    #[test]
    fn switching_is_sat_or_sgn() {
        assert_eq!(switching(10.0, 5.0), 1.0);
        assert_eq!(switching(-2.5, 5.0), -0.5);
        assert_eq!(switching(1e-9, 0.0), 1.0);
        assert_eq!(switching(-1e-9, 0.0), -1.0);
        assert_eq!(switching(0.0, 0.0), 0.0);
    }

    #[test]
    fn on_the_reference_at_rest_only_gravity_is_compensated() {
        // Holding theta = 0 with P_L = 0: no torque needed, no flow: zero current.
        let d = PlantParams::default().derived();
        let law = SlidingModeLaw::new(d, SmcGains::default());
        let out = law.evaluate(&PlantState::default(), &RefSample::default());
        assert_eq!(out.surface, 0.0);
        assert!(out.current_a.abs() < 1e-12);
    }

    #[test]
    fn a_positive_angle_error_drives_the_current_negative() {
        // e = theta - theta_d > 0 must push back: the sign the paper's Eq. 28 gets wrong.
        let d = PlantParams {
            gravity_torque: 0.0,
            ..PlantParams::default()
        }
        .derived();
        let law = SlidingModeLaw::new(d, SmcGains::default());
        let x = PlantState {
            theta_rad: 0.01,
            ..PlantState::default()
        };
        let out = law.evaluate(&x, &RefSample::default());
        assert!(out.surface > 0.0);
        assert!(out.current_a < 0.0, "{out:?}");
    }

    #[test]
    fn output_is_saturated() {
        let d = PlantParams::default().derived();
        let law = SlidingModeLaw::new(d, SmcGains::default());
        // A reference jerk far beyond what the valve can deliver.
        let r = RefSample {
            jerk_rad_s3: 1.0e7,
            ..RefSample::default()
        };
        let out = law.evaluate(&PlantState::default(), &r);
        assert_eq!(out.current_a, d.current_limit);
        let r = RefSample {
            jerk_rad_s3: -1.0e7,
            ..RefSample::default()
        };
        assert_eq!(
            law.evaluate(&PlantState::default(), &r).current_a,
            -d.current_limit
        );
    }
}
