//! Physical parameters of the actuator (the `[plant]` section of the config) and the
//! coefficients derived from them.

use serde::{Deserialize, Serialize};

/// Physical parameters of the rotary electrohydraulic actuator, SI units.
///
/// Key names follow the paper (and `plant-nominal.toml`); the unit of every key is in its
/// doc comment. Defaults are the project's documented nominal set.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct PlantParams {
    /// Moment of inertia about the hip axis, kg m^2.
    pub J: f64,
    /// Viscous damping (the paper's b*R), N m s/rad.
    pub B: f64,
    /// Arc radius of the curved piston, m.
    pub R: f64,
    /// Piston diameter, m.
    pub piston_diameter: f64,
    /// Rod diameter, m.
    pub rod_diameter: f64,
    /// Area ratio A2/A1, dimensionless.
    pub eta: f64,
    /// Effective bulk modulus of the oil, Pa.
    pub beta_e: f64,
    /// Total volume of both chambers and lines, m^3.
    pub Vt: f64,
    /// Internal leakage coefficient, m^3/(s Pa).
    pub Ci: f64,
    /// External leakage coefficient, m^3/(s Pa).
    pub Ce: f64,
    /// Orifice discharge coefficient, dimensionless.
    pub Cd: f64,
    /// Spool area gradient, m.
    pub w: f64,
    /// Supply pressure, Pa.
    pub Ps: f64,
    /// Oil density, kg/m^3.
    pub rho: f64,
    /// Servo-valve rated current, A (100 % of the command range).
    pub rated_current: f64,
    /// Valve gain: spool opening per current, m/A.
    pub Kv: f64,
    /// First-order valve time constant, s (used only when `valve_lag` is true).
    pub tau_v: f64,
    /// Model the valve's first-order lag as a fourth state (the paper neglects it, Eq. 12).
    pub valve_lag: bool,
    /// Gravity torque amplitude, N m: T_L = gravity_torque * sin(theta) + disturbance.
    pub gravity_torque: f64,
    /// Pressure band around zero orifice pressure drop treated as laminar, Pa.
    pub laminar_band: f64,
    /// Valve current saturation, A (defaults to the rated current).
    pub current_limit: f64,
    /// Dead time on the measured output, s.
    pub dead_time_s: f64,
    /// RK4 substep, s (the 1 ms tick is split into substeps of this length).
    pub rk4_step_s: f64,
    /// Resolution of the angle measurement, rad (0: ideal). The CAN protocol carries
    /// 1e-4 rad.
    pub angle_resolution_rad: f64,
    /// Resolution of the pressure measurement, Pa (0: ideal). The CAN protocol carries
    /// 1 kPa.
    pub pressure_resolution_pa: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            J: 1.0,
            B: 5.0,
            R: 0.05,
            piston_diameter: 0.020,
            rod_diameter: 0.010,
            eta: 1.0,
            beta_e: 7.0e8,
            Vt: 3.0e-5,
            Ci: 1.5e-13,
            Ce: 1.0e-13,
            Cd: 0.62,
            w: 8.0e-3,
            Ps: 10.0e6,
            rho: 850.0,
            rated_current: 0.010,
            Kv: 1.2827e-2,
            tau_v: 1.6e-3,
            valve_lag: false,
            gravity_torque: 23.5,
            laminar_band: 0.2e6,
            current_limit: 0.010,
            dead_time_s: 0.0,
            rk4_step_s: 1.0e-4,
            angle_resolution_rad: 0.0,
            pressure_resolution_pa: 0.0,
        }
    }
}

/// A parameter that failed validation: the workspace's one validation error.
pub use ehs_invalid::Invalid;

/// Checks that `value` is finite and inside `[lo, hi]`.
pub fn check_range(key: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if !value.is_finite() {
        return Err(Invalid::new(
            key,
            format!("must be a finite number, got {value}"),
        ));
    }
    if value < lo || value > hi {
        return Err(Invalid::new(
            key,
            format!("must be in [{lo:e}, {hi:e}], got {value:e}"),
        ));
    }
    Ok(())
}

/// Checks that `value` is finite and strictly positive, at most `hi`.
pub fn check_positive(key: &'static str, value: f64, hi: f64) -> Result<(), Invalid> {
    if !value.is_finite() {
        return Err(Invalid::new(
            key,
            format!("must be a finite number, got {value}"),
        ));
    }
    if value <= 0.0 || value > hi {
        return Err(Invalid::new(
            key,
            format!("must be in (0, {hi:e}], got {value:e}"),
        ));
    }
    Ok(())
}

impl PlantParams {
    /// Rejects non-finite, non-physical or absurd values (ranges are generous physical
    /// bounds, not tuning advice).
    pub fn validate(&self) -> Result<(), Invalid> {
        check_positive("J", self.J, 1.0e3)?;
        check_range("B", self.B, 0.0, 1.0e4)?;
        check_positive("R", self.R, 1.0)?;
        check_positive("piston_diameter", self.piston_diameter, 1.0)?;
        check_range("rod_diameter", self.rod_diameter, 0.0, 1.0)?;
        if self.rod_diameter >= self.piston_diameter {
            return Err(Invalid::new(
                "rod_diameter",
                format!(
                    "must be smaller than piston_diameter ({} m), got {} m",
                    self.piston_diameter, self.rod_diameter
                ),
            ));
        }
        check_positive("eta", self.eta, 10.0)?;
        check_positive("beta_e", self.beta_e, 1.0e10)?;
        check_positive("Vt", self.Vt, 1.0)?;
        check_range("Ci", self.Ci, 0.0, 1.0e-8)?;
        check_range("Ce", self.Ce, 0.0, 1.0e-8)?;
        check_positive("Cd", self.Cd, 1.0)?;
        check_positive("w", self.w, 1.0)?;
        check_positive("Ps", self.Ps, 1.0e8)?;
        check_positive("rho", self.rho, 2.0e4)?;
        check_positive("rated_current", self.rated_current, 10.0)?;
        check_positive("Kv", self.Kv, 10.0)?;
        check_positive("tau_v", self.tau_v, 1.0)?;
        check_range("gravity_torque", self.gravity_torque, -1.0e4, 1.0e4)?;
        check_positive("laminar_band", self.laminar_band, self.Ps)?;
        check_positive("current_limit", self.current_limit, 10.0)?;
        check_range("dead_time_s", self.dead_time_s, 0.0, 1.0)?;
        check_positive("rk4_step_s", self.rk4_step_s, 1.0e-3)?;
        check_range("angle_resolution_rad", self.angle_resolution_rad, 0.0, 0.1)?;
        check_range(
            "pressure_resolution_pa",
            self.pressure_resolution_pa,
            0.0,
            1.0e6,
        )?;
        Ok(())
    }

    /// What a sensor with the configured resolutions reports for `state` (angle and
    /// load pressure rounded to their resolutions; unchanged where a resolution is 0).
    pub fn measured(&self, state: &crate::PlantState) -> crate::PlantState {
        let round = |x: f64, q: f64| if q > 0.0 { (x / q).round() * q } else { x };
        crate::PlantState {
            theta_rad: round(state.theta_rad, self.angle_resolution_rad),
            pl_pa: round(state.pl_pa, self.pressure_resolution_pa),
            ..*state
        }
    }

    /// Piston area A1 = pi/4 (D^2 - d^2), m^2.
    pub fn piston_area_m2(&self) -> f64 {
        std::f64::consts::FRAC_PI_4
            * (self.piston_diameter * self.piston_diameter - self.rod_diameter * self.rod_diameter)
    }

    /// Coefficients derived from the parameters.
    pub fn derived(&self) -> Derived {
        let eta = self.eta;
        let e2 = eta * eta;
        let e3 = e2 * eta;
        let a1r = self.piston_area_m2() * self.R;
        // Eq. 9 with the printed "1 + n" read as 1 + eta (model-notes.md).
        let ctp = (1.0 + eta) / (1.0 + e3) * self.Ci + self.Ce / (1.0 + e2);
        let cts = e2 * (e2 - 1.0) / ((1.0 + e2) * (1.0 + e3)) * self.Ce;
        let kh = 2.0 * (1.0 + e2) * self.beta_e / self.Vt;
        Derived {
            a1r,
            kh,
            ctp,
            cts,
            j: self.J,
            inv_j: 1.0 / self.J,
            flow_per_xv: self.Cd * self.w / self.rho.sqrt(),
            b: self.B,
            ps: self.Ps,
            flow_gain: self.Cd * self.w * self.Kv / self.rho.sqrt(),
            gravity_torque: self.gravity_torque,
            laminar_band: self.laminar_band,
            kv: self.Kv,
            tau_v: self.tau_v,
            valve_lag: self.valve_lag,
            current_limit: self.current_limit,
        }
    }
}

/// Coefficients of the state equations, precomputed from [`PlantParams`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Derived {
    /// Displacement per radian A1*R, m^3/rad.
    pub a1r: f64,
    /// Hydraulic stiffness factor kh = 2(1+eta^2) beta_e / Vt, Pa/m^3.
    pub kh: f64,
    /// Total leakage coefficient acting on P_L, m^3/(s Pa).
    pub ctp: f64,
    /// Leakage coefficient acting on Ps (zero for eta = 1), m^3/(s Pa).
    pub cts: f64,
    /// Inertia, kg m^2.
    pub j: f64,
    /// 1/J, 1/(kg m^2) (a multiplication on the integration's critical path).
    pub(crate) inv_j: f64,
    /// Cd*w/sqrt(rho): flow per spool opening and sqrt(Pa), m^2/(s sqrt(Pa)).
    pub(crate) flow_per_xv: f64,
    /// Damping, N m s/rad.
    pub b: f64,
    /// Supply pressure, Pa.
    pub ps: f64,
    /// Cd*w*Kv/sqrt(rho): flow per (A sqrt(Pa)), m^3/(s A sqrt(Pa)).
    pub flow_gain: f64,
    /// Gravity torque amplitude, N m.
    pub gravity_torque: f64,
    /// Laminar band of the orifice, Pa.
    pub laminar_band: f64,
    /// Valve gain, m/A.
    pub kv: f64,
    /// Valve time constant, s.
    pub tau_v: f64,
    /// Whether the valve lag state is active.
    pub valve_lag: bool,
    /// Current saturation, A.
    pub current_limit: f64,
}

impl Derived {
    /// The same actuator with the valve's flow gain scaled by `scale` (the spool opening
    /// per current, `Kv`, and everything that follows from it).
    pub fn with_flow_scale(mut self, scale: f64) -> Self {
        self.kv *= scale;
        self.flow_gain *= scale;
        self
    }

    /// The same actuator with its leakage coefficients scaled by `scale`.
    pub fn with_leakage_scale(mut self, scale: f64) -> Self {
        self.ctp *= scale;
        self.cts *= scale;
        self
    }

    /// The same actuator with its hydraulic stiffness kh (bulk modulus over volume)
    /// scaled by `scale`.
    pub fn with_stiffness_scale(mut self, scale: f64) -> Self {
        self.kh *= scale;
        self
    }

    /// The same actuator with its supply pressure scaled by `scale`.
    pub fn with_supply_scale(mut self, scale: f64) -> Self {
        self.ps *= scale;
        self
    }

    /// The same actuator with the mechanics replaced: inertia `j` (kg m^2), damping `b`
    /// (N m s/rad) and gravity torque amplitude `gravity_torque` (N m).
    pub fn with_mechanics(mut self, j: f64, b: f64, gravity_torque: f64) -> Self {
        self.j = j;
        self.inv_j = 1.0 / j;
        self.b = b;
        self.gravity_torque = gravity_torque;
        self
    }

    /// phi1 = B/J, 1/s (Eq. 17).
    pub fn phi1(&self) -> f64 {
        self.b / self.j
    }
    /// phi2 = A1 R / J, m^3/(kg m^2) i.e. rad/s^2 per Pa (Eq. 17).
    pub fn phi2(&self) -> f64 {
        self.a1r / self.j
    }
    /// psi1 = kh A1 R, Pa/rad (Eq. 17).
    pub fn psi1(&self) -> f64 {
        self.kh * self.a1r
    }
    /// psi2 = kh Ctp, 1/s (Eq. 17).
    pub fn psi2(&self) -> f64 {
        self.kh * self.ctp
    }
    /// H = kh Cd w Kv / sqrt(rho) (Eq. 17): dP_L/dt per unit u0.
    pub fn h(&self) -> f64 {
        self.kh * self.flow_gain
    }
    /// Maximum torque A1 R Ps, N m.
    pub fn max_torque_nm(&self) -> f64 {
        self.a1r * self.ps
    }
    /// No-load speed at full opening (rated current, P_L = 0), rad/s.
    pub fn no_load_speed_rad_s(&self, rated_current_a: f64) -> f64 {
        self.flow_gain * rated_current_a * self.ps.sqrt() / self.a1r
    }
    /// Hydraulic natural frequency sqrt(kh (A1 R)^2 / J), rad/s (the paper's
    /// 4 beta_e (A1 R)^2 / (Vt J) for eta = 1).
    pub fn hydraulic_natural_frequency_rad_s(&self) -> f64 {
        (self.kh * self.a1r * self.a1r / self.j).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn derived_figures_match_the_nominal_set() {
        let p = PlantParams::default();
        let d = p.derived();
        assert!(rel(d.a1r, 1.178e-5) < 1e-3, "A1*R = {}", d.a1r);
        assert!(rel(d.max_torque_nm(), 117.8) < 1e-3);
        assert!(rel(d.no_load_speed_rad_s(p.rated_current), 5.86) < 2e-3);
        let no_load_flow_l_min = d.no_load_speed_rad_s(p.rated_current) * d.a1r * 60.0e3;
        assert!(rel(no_load_flow_l_min, 4.14) < 2e-3, "{no_load_flow_l_min}");
        assert!(rel(d.hydraulic_natural_frequency_rad_s(), 113.8) < 2e-3);
        // eta = 1: Ctp = Ci + Ce/2, Cts = 0.
        assert!(rel(d.ctp, 2.0e-13) < 1e-12);
        assert_eq!(d.cts, 0.0);
    }

    #[test]
    fn measurement_is_rounded_to_the_resolution() {
        let p = PlantParams {
            angle_resolution_rad: 1e-4,
            pressure_resolution_pa: 1e3,
            ..PlantParams::default()
        };
        let s = crate::PlantState {
            theta_rad: 0.123_456,
            omega_rad_s: 1.0,
            pl_pa: 12_345.6,
            xv_m: 0.0,
        };
        let m = p.measured(&s);
        assert!((m.theta_rad - 0.1235).abs() < 1e-12);
        assert!((m.pl_pa - 12_000.0).abs() < 1e-9);
        assert_eq!(m.omega_rad_s, 1.0);
        assert_eq!(PlantParams::default().measured(&s), s);
    }

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        PlantParams::default().validate().unwrap();
        let bad = PlantParams {
            beta_e: f64::NAN,
            ..PlantParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "beta_e");
        let bad = PlantParams {
            J: -1.0,
            ..PlantParams::default()
        };
        let e = bad.validate().unwrap_err();
        assert_eq!(e.key, "J");
        assert!(e.reason.contains("-1"), "{}", e.reason);
        let bad = PlantParams {
            rod_diameter: 0.03,
            ..PlantParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "rod_diameter");
    }
}
