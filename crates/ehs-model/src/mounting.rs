//! How a joint's actuator is mounted on the exoskeleton: the sensor's raw angle and the
//! joint's angle (flexion positive) differ by a sign and an offset.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::Invalid;

/// The map between a joint's own coordinates (flexion positive, the controller's, the
/// trajectory's and the limits') and its actuator's raw ones (the sensor's angle, the
/// valve's current, the load pressure): `joint = angle_sign * raw + angle_offset_rad`
/// for angles, `joint = angle_sign * raw` for rates, currents and pressures.
///
/// The two hips of an exoskeleton are mirror images: the same actuator flexes the left hip
/// turning one way and the right hip turning the other, so one of them has
/// `angle_sign = -1`. The default is the identity (a single joint, today's behaviour).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mounting {
    /// +1 (raw angle increases with flexion) or -1 (mirrored).
    pub angle_sign: f64,
    /// Joint angle at raw angle 0, rad (in [-pi, pi]).
    pub angle_offset_rad: f64,
}

impl Default for Mounting {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Mounting {
    /// Raw coordinates are joint coordinates.
    pub const IDENTITY: Self = Self {
        angle_sign: 1.0,
        angle_offset_rad: 0.0,
    };

    /// The joint angle (rad) of the raw sensor angle `raw_rad`.
    pub fn joint_angle(&self, raw_rad: f64) -> f64 {
        self.angle_sign * raw_rad + self.angle_offset_rad
    }

    /// The raw sensor angle (rad) of the joint angle `joint_rad`: the inverse of
    /// [`Self::joint_angle`].
    pub fn raw_angle(&self, joint_rad: f64) -> f64 {
        self.angle_sign * (joint_rad - self.angle_offset_rad)
    }

    /// A rate, valve current or load pressure from one coordinate system to the other
    /// (either way: the sign alone, its own inverse).
    pub fn by_sign(&self, value: f64) -> f64 {
        self.angle_sign * value
    }

    /// Checks that the sign is +1 or -1 and the offset finite and within half a turn.
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.angle_sign != 1.0 && self.angle_sign != -1.0 {
            return Err(Invalid::new(
                "angle_sign",
                format!(
                    "must be 1 or -1 (-1: the joint flexes as the sensor's angle decreases), \
                     got {}",
                    self.angle_sign
                ),
            ));
        }
        let offset = self.angle_offset_rad;
        if !(offset.is_finite() && (-PI..=PI).contains(&offset)) {
            return Err(Invalid::new(
                "angle_offset_rad",
                format!("must be in [-3.1416, 3.1416] rad (half a turn), got {offset}"),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_identity_changes_nothing() {
        let m = Mounting::default();
        assert_eq!(m, Mounting::IDENTITY);
        for x in [-1.0, 0.0, 0.3, 2.5] {
            assert_eq!(m.joint_angle(x), x);
            assert_eq!(m.raw_angle(x), x);
            assert_eq!(m.by_sign(x), x);
        }
        assert!(m.validate().is_ok());
    }

    #[test]
    fn a_mirrored_joint_with_an_offset_maps_both_ways() {
        let m = Mounting {
            angle_sign: -1.0,
            angle_offset_rad: 0.1,
        };
        // Raw 0.3 rad: joint -0.3 + 0.1 = -0.2 rad; and back.
        assert!((m.joint_angle(0.3) + 0.2).abs() < 1e-15);
        for joint in [-0.5, -0.2, 0.0, 0.7] {
            assert!((m.joint_angle(m.raw_angle(joint)) - joint).abs() < 1e-15);
        }
        // Flexion (joint angle up) is the raw angle down; a current or a pressure that
        // flexes the joint is a negative raw one.
        assert!(m.raw_angle(0.5) < m.raw_angle(0.4));
        assert_eq!(m.by_sign(0.004), -0.004);
        assert_eq!(m.by_sign(m.by_sign(2.0e6)), 2.0e6);
        assert!(m.validate().is_ok());
    }

    #[test]
    fn only_a_sign_and_half_a_turn_of_offset_are_accepted() {
        for sign in [0.0, 2.0, -0.5, f64::NAN] {
            let m = Mounting {
                angle_sign: sign,
                ..Mounting::IDENTITY
            };
            assert_eq!(m.validate().unwrap_err().key, "angle_sign", "{sign}");
        }
        for offset in [3.2, -4.0, f64::NAN, f64::INFINITY] {
            let m = Mounting {
                angle_offset_rad: offset,
                ..Mounting::IDENTITY
            };
            assert_eq!(m.validate().unwrap_err().key, "angle_offset_rad");
        }
    }
}
