//! Normalised transition shapes s(x), x in [0, 1], s(0) = 0, s(1) = 1.

use crate::poly::{self, Poly7};

/// Shape of a transition between two angles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Shape {
    /// Septic smoothstep `s(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7`: its first, second and third
    /// derivatives vanish at both ends, so velocity, acceleration and jerk are continuous.
    #[default]
    Septic,
    /// Minimum-jerk quintic `s(x) = 10x^3 - 15x^4 + 6x^5`: velocity and acceleration are
    /// continuous, but the jerk jumps from 0 to `60 * delta / T^3` at both ends, and the
    /// sliding-mode law passes that jump straight into the valve current.
    MinimumJerk,
}

const SEPTIC: Poly7 = [0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0];
const MINIMUM_JERK: Poly7 = [0.0, 0.0, 0.0, 10.0, -15.0, 6.0, 0.0, 0.0];

impl Shape {
    /// `[s, s', s'', s''']` at `x`; 0 before the transition, held at 1 after it.
    pub(crate) fn eval(self, x: f64) -> [f64; 4] {
        if x <= 0.0 {
            [0.0; 4]
        } else if x >= 1.0 {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            let c = match self {
                Self::Septic => &SEPTIC,
                Self::MinimumJerk => &MINIMUM_JERK,
            };
            poly::eval(c, x)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn septic_has_three_vanishing_derivatives_at_both_ends() {
        for x in [1e-9, 1.0 - 1e-9] {
            let d = Shape::Septic.eval(x);
            assert!(
                d[1].abs() < 1e-12 && d[2].abs() < 1e-12 && d[3].abs() < 1e-6,
                "{d:?}"
            );
        }
        assert!((Shape::Septic.eval(0.5)[0] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn minimum_jerk_jerk_jumps_at_the_ends() {
        assert!((Shape::MinimumJerk.eval(1e-9)[3] - 60.0).abs() < 1e-6);
        assert!((Shape::MinimumJerk.eval(1.0 - 1e-9)[3] - 60.0).abs() < 1e-6);
        assert_eq!(Shape::MinimumJerk.eval(1.0), [1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn shapes_are_monotone() {
        for shape in [Shape::Septic, Shape::MinimumJerk] {
            let mut prev = 0.0;
            for i in 0..=1000 {
                let s = shape.eval(f64::from(i) / 1000.0)[0];
                assert!(s >= prev && (0.0..=1.0).contains(&s));
                prev = s;
            }
        }
    }
}
