//! The `[limits]` section: trip limits (a fault), the soft angle band (hold), and the
//! current limiter (saturation, never a trip).

use ehs_model::{Invalid, check_positive, check_range};
use serde::{Deserialize, Serialize};

use crate::fault::{Fault, FaultKind};

/// Joint limits. Angles in degrees at the boundary (converted once to rad inside).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsParams {
    /// Lower soft limit, deg: below it the joint is held there under control.
    pub angle_soft_min_deg: f64,
    /// Upper soft limit, deg.
    pub angle_soft_max_deg: f64,
    /// Lower hard limit, deg: crossing it is a category-1 trip.
    pub angle_hard_min_deg: f64,
    /// Upper hard limit, deg.
    pub angle_hard_max_deg: f64,
    /// Largest |speed|, rad/s (trip).
    pub velocity_max_rad_s: f64,
    /// Largest chamber pressure P1 or P2, Pa (trip).
    pub pressure_max_pa: f64,
    /// Largest |hydraulic torque| A1*R*P_L, N m (trip).
    pub torque_max_nm: f64,
    /// Largest |valve current| commanded, A (saturation).
    pub current_max_a: f64,
    /// Largest current slew rate, A/s (saturation).
    pub current_slew_a_per_s: f64,
}

impl Default for LimitsParams {
    fn default() -> Self {
        Self {
            angle_soft_min_deg: -20.0,
            angle_soft_max_deg: 45.0,
            angle_hard_min_deg: -30.0,
            angle_hard_max_deg: 60.0,
            velocity_max_rad_s: 5.0,
            pressure_max_pa: 11.0e6,
            torque_max_nm: 100.0,
            current_max_a: 0.010,
            current_slew_a_per_s: 5.0,
        }
    }
}

impl LimitsParams {
    /// Rejects non-finite values and inconsistent bands (hard must enclose soft).
    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("angle_soft_min_deg", self.angle_soft_min_deg, -180.0, 180.0)?;
        check_range("angle_soft_max_deg", self.angle_soft_max_deg, -180.0, 180.0)?;
        check_range("angle_hard_min_deg", self.angle_hard_min_deg, -180.0, 180.0)?;
        check_range("angle_hard_max_deg", self.angle_hard_max_deg, -180.0, 180.0)?;
        if self.angle_soft_min_deg >= self.angle_soft_max_deg {
            return Err(Invalid::new(
                "angle_soft_max_deg",
                format!(
                    "must be above angle_soft_min_deg ({}), got {}",
                    self.angle_soft_min_deg, self.angle_soft_max_deg
                ),
            ));
        }
        if self.angle_hard_min_deg >= self.angle_soft_min_deg {
            return Err(Invalid::new(
                "angle_hard_min_deg",
                format!(
                    "must be below angle_soft_min_deg ({}), got {}",
                    self.angle_soft_min_deg, self.angle_hard_min_deg
                ),
            ));
        }
        if self.angle_hard_max_deg <= self.angle_soft_max_deg {
            return Err(Invalid::new(
                "angle_hard_max_deg",
                format!(
                    "must be above angle_soft_max_deg ({}), got {}",
                    self.angle_soft_max_deg, self.angle_hard_max_deg
                ),
            ));
        }
        check_positive("velocity_max_rad_s", self.velocity_max_rad_s, 100.0)?;
        check_positive("pressure_max_pa", self.pressure_max_pa, 1.0e8)?;
        check_positive("torque_max_nm", self.torque_max_nm, 1.0e5)?;
        check_positive("current_max_a", self.current_max_a, 10.0)?;
        check_positive("current_slew_a_per_s", self.current_slew_a_per_s, 1.0e4)?;
        Ok(())
    }

    /// The limits in SI units, for the real-time thread.
    pub fn si(&self) -> Limits {
        Limits {
            soft_min_rad: self.angle_soft_min_deg.to_radians(),
            soft_max_rad: self.angle_soft_max_deg.to_radians(),
            hard_min_rad: self.angle_hard_min_deg.to_radians(),
            hard_max_rad: self.angle_hard_max_deg.to_radians(),
            velocity_max_rad_s: self.velocity_max_rad_s,
            pressure_max_pa: self.pressure_max_pa,
            torque_max_nm: self.torque_max_nm,
            current_max_a: self.current_max_a,
            current_slew_a_per_s: self.current_slew_a_per_s,
        }
    }
}

/// The measured quantities the limits apply to.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointReading {
    /// Angle, rad.
    pub theta_rad: f64,
    /// Speed (estimated), rad/s.
    pub omega_rad_s: f64,
    /// Chamber pressures, Pa (None where not measured).
    pub p1_pa: Option<f64>,
    /// Chamber pressure 2, Pa.
    pub p2_pa: Option<f64>,
    /// Hydraulic torque A1*R*P_L, N m (None without pressures).
    pub torque_nm: Option<f64>,
}

/// [`LimitsParams`] in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Soft band, rad.
    pub soft_min_rad: f64,
    /// Soft band, rad.
    pub soft_max_rad: f64,
    /// Hard band, rad.
    pub hard_min_rad: f64,
    /// Hard band, rad.
    pub hard_max_rad: f64,
    /// Speed trip, rad/s.
    pub velocity_max_rad_s: f64,
    /// Pressure trip, Pa.
    pub pressure_max_pa: f64,
    /// Torque trip, N m.
    pub torque_max_nm: f64,
    /// Current saturation, A.
    pub current_max_a: f64,
    /// Current slew saturation, A/s.
    pub current_slew_a_per_s: f64,
}

impl Limits {
    /// The first trip limit `r` crosses, if any (angle, speed, pressure, torque).
    pub fn trip(&self, r: &JointReading) -> Option<Fault> {
        if r.theta_rad < self.hard_min_rad || r.theta_rad > self.hard_max_rad {
            return Some(Fault::new(FaultKind::AngleLimit, r.theta_rad));
        }
        if r.omega_rad_s.abs() > self.velocity_max_rad_s {
            return Some(Fault::new(FaultKind::VelocityLimit, r.omega_rad_s));
        }
        for p in [r.p1_pa, r.p2_pa].into_iter().flatten() {
            if p > self.pressure_max_pa {
                return Some(Fault::new(FaultKind::PressureLimit, p));
            }
        }
        match r.torque_nm {
            Some(t) if t.abs() > self.torque_max_nm => Some(Fault::new(FaultKind::TorqueLimit, t)),
            _ => None,
        }
    }

    /// True when `theta_rad` is outside the soft band (hold there under control).
    pub fn outside_soft_band(&self, theta_rad: f64) -> bool {
        theta_rad < self.soft_min_rad || theta_rad > self.soft_max_rad
    }

    /// The nearest angle inside the soft band.
    pub fn clamp_to_soft_band(&self, theta_rad: f64) -> f64 {
        theta_rad.clamp(self.soft_min_rad, self.soft_max_rad)
    }

    /// Saturates `desired_a` to the current limit and the slew rate from `previous_a`
    /// over `period_s`; NaN gives zero.
    pub fn limit_current(&self, desired_a: f64, previous_a: f64, period_s: f64) -> f64 {
        if desired_a.is_nan() {
            return 0.0;
        }
        let step = self.current_slew_a_per_s * period_s;
        desired_a
            .clamp(previous_a - step, previous_a + step)
            .clamp(-self.current_max_a, self.current_max_a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn defaults_are_valid_and_bands_must_nest() {
        LimitsParams::default().validate().unwrap();
        let bad = LimitsParams {
            angle_hard_max_deg: 40.0,
            ..LimitsParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "angle_hard_max_deg");
        let bad = LimitsParams {
            velocity_max_rad_s: f64::NAN,
            ..LimitsParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "velocity_max_rad_s");
    }

    #[test]
    fn each_trip_limit_is_detected() {
        let l = LimitsParams::default().si();
        let ok = JointReading {
            p1_pa: Some(5e6),
            p2_pa: Some(5e6),
            torque_nm: Some(10.0),
            ..JointReading::default()
        };
        assert_eq!(l.trip(&ok), None);
        let cases = [
            (
                JointReading {
                    theta_rad: 1.2,
                    ..ok
                },
                FaultKind::AngleLimit,
            ),
            (
                JointReading {
                    theta_rad: -0.6,
                    ..ok
                },
                FaultKind::AngleLimit,
            ),
            (
                JointReading {
                    omega_rad_s: -6.0,
                    ..ok
                },
                FaultKind::VelocityLimit,
            ),
            (
                JointReading {
                    p2_pa: Some(12e6),
                    ..ok
                },
                FaultKind::PressureLimit,
            ),
            (
                JointReading {
                    torque_nm: Some(-101.0),
                    ..ok
                },
                FaultKind::TorqueLimit,
            ),
        ];
        for (reading, kind) in cases {
            assert_eq!(l.trip(&reading).map(|f| f.kind), Some(kind), "{reading:?}");
        }
    }

    #[test]
    fn soft_band_is_inside_the_hard_band() {
        let l = LimitsParams::default().si();
        assert!(l.outside_soft_band(50f64.to_radians()));
        assert!(!l.outside_soft_band(0.0));
        assert_eq!(l.clamp_to_soft_band(1.0), l.soft_max_rad);
    }

    proptest! {
        #[test]
        fn limited_current_respects_limit_and_slew(desired in -1.0f64..1.0, previous in -0.01f64..0.01) {
            let l = LimitsParams::default().si();
            let u = l.limit_current(desired, previous, 1e-3);
            prop_assert!(u.abs() <= l.current_max_a);
            prop_assert!((u - previous).abs() <= l.current_slew_a_per_s * 1e-3 + 1e-15);
        }
    }

    #[test]
    fn nan_current_is_zero() {
        let l = LimitsParams::default().si();
        assert_eq!(l.limit_current(f64::NAN, 0.005, 1e-3), 0.0);
    }
}
