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

    /// The largest `|s^(k)(x)|` over [0, 1] for k = 0..=4, from the closed forms. Septic,
    /// with `u = x - 1/2`: `s' = 140 (1/4 - u^2)^3` peaks at 35/16, `s'' = -840 u (1/4 -
    /// u^2)^2` at `u^2 = 1/20` (84 sqrt(5) / 25), `s'''` at the middle (52.5), `s''''` at
    /// both ends (840, where it steps to 0). Minimum jerk: 15/8, 10 / sqrt(3), 60, 360.
    pub(crate) fn derivative_peaks(self) -> [f64; 5] {
        match self {
            Self::Septic => [1.0, 35.0 / 16.0, 84.0 * 5f64.sqrt() / 25.0, 52.5, 840.0],
            Self::MinimumJerk => [1.0, 15.0 / 8.0, 10.0 / 3f64.sqrt(), 60.0, 360.0],
        }
    }

    /// Where in [0, 1] `|s'|` and `|s''|` reach those peaks (the first of two for `s''`).
    pub(crate) fn peak_positions(self) -> (f64, f64) {
        match self {
            Self::Septic => (0.5, 0.5 - 0.05f64.sqrt()),
            Self::MinimumJerk => (0.5, 0.5 - 3f64.sqrt() / 6.0),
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
    fn derivative_peaks_are_the_largest_derivatives() {
        for shape in [Shape::Septic, Shape::MinimumJerk] {
            let peaks = shape.derivative_peaks();
            let n = 200_000;
            let mut found = [0.0_f64; 5];
            // Inside the transition: the minimum-jerk jerk steps at both ends.
            let mut previous = shape.eval(1.0 / f64::from(n))[3];
            for i in 2..n {
                let x = f64::from(i) / f64::from(n);
                let d = shape.eval(x);
                for k in 0..4 {
                    found[k] = found[k].max(d[k].abs());
                }
                // The fourth derivative from differences of the third.
                found[4] = found[4].max(((d[3] - previous) * f64::from(n)).abs());
                previous = d[3];
            }
            let (xv, xa) = shape.peak_positions();
            let (dv, da) = (shape.eval(xv)[1], shape.eval(xa)[2]);
            assert!((dv - peaks[1]).abs() < 1e-12, "{shape:?}: s'({xv}) = {dv}");
            assert!(
                (da.abs() - peaks[2]).abs() < 1e-12,
                "{shape:?}: s''({xa}) = {da}"
            );
            for k in 0..5 {
                assert!(
                    found[k] <= peaks[k] * (1.0 + 1e-9) && found[k] >= peaks[k] * (1.0 - 1e-3),
                    "{shape:?} derivative {k}: {} vs {}",
                    found[k],
                    peaks[k]
                );
            }
        }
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
