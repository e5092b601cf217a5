//! Monotone piecewise-cubic Hermite interpolation (Steffen's slopes), held constant
//! beyond the samples.

/// The interpolant through `(times_s, angles_rad)` (at least two samples, increasing
/// times): on each interval a cubic Hermite with the slopes of M. Steffen (A&A 239, 1990):
/// the slope of the parabola through the sample and its neighbours, limited to twice the
/// smaller neighbouring secant, and zero at a local extremum and at both ends. Slopes
/// within twice the secants keep each cubic monotone between its two samples (Fritsch
/// and Carlson's condition), so the curve never leaves the range of the samples; it is C1,
/// and so is its constant extension before the first and after the last sample. Where the
/// limit does not bite the slope is second-order accurate (exact for a parabola).
#[derive(Debug)]
pub(crate) struct Pchip<'a> {
    times_s: &'a [f64],
    angles_rad: &'a [f64],
    slopes: Vec<f64>,
}

impl<'a> Pchip<'a> {
    pub(crate) fn new(times_s: &'a [f64], angles_rad: &'a [f64]) -> Self {
        let n = times_s.len();
        let secant = |i: usize| (angles_rad[i + 1] - angles_rad[i]) / (times_s[i + 1] - times_s[i]);
        let mut slopes = vec![0.0; n];
        for i in 1..n - 1 {
            let (d0, d1) = (secant(i - 1), secant(i));
            if d0 * d1 <= 0.0 {
                continue;
            }
            let (h0, h1) = (times_s[i] - times_s[i - 1], times_s[i + 1] - times_s[i]);
            let parabola = (d0 * h1 + d1 * h0) / (h0 + h1);
            let limit = d0.abs().min(d1.abs()).min(0.5 * parabola.abs());
            slopes[i] = 2.0 * limit.copysign(d0);
        }
        Self {
            times_s,
            angles_rad,
            slopes,
        }
    }

    /// Which piece holds `t_s`: 0 before the first sample, `i + 1` on the interval from
    /// sample `i`, `n` from the last sample on.
    pub(crate) fn piece(&self, t_s: f64) -> usize {
        self.times_s.partition_point(|&ti| ti <= t_s)
    }

    /// Taylor coefficients `[f, f' L, f'' L^2 / 2, f''' L^3 / 6]` at `t_s` of the
    /// polynomial of `piece`, time derivatives scaled by `span_s = L`: the cubic in
    /// `z = (t - t_s) / L`.
    pub(crate) fn taylor(&self, piece: usize, t_s: f64, span_s: f64) -> [f64; 4] {
        let n = self.times_s.len();
        if piece == 0 || piece == n {
            let hold = self.angles_rad[if piece == 0 { 0 } else { n - 1 }];
            return [hold, 0.0, 0.0, 0.0];
        }
        let i = piece - 1;
        let h = self.times_s[i + 1] - self.times_s[i];
        let (y0, y1) = (self.angles_rad[i], self.angles_rad[i + 1]);
        let (m0, m1) = (h * self.slopes[i], h * self.slopes[i + 1]);
        // The cubic in x = (t - t_i) / h.
        let c = [
            y0,
            m0,
            3.0 * (y1 - y0) - 2.0 * m0 - m1,
            2.0 * (y0 - y1) + m0 + m1,
        ];
        let x = (t_s - self.times_s[i]) / h;
        let taylor_x = [
            ((c[3] * x + c[2]) * x + c[1]) * x + c[0],
            (3.0 * c[3] * x + 2.0 * c[2]) * x + c[1],
            3.0 * c[3] * x + c[2],
            c[3],
        ];
        let r = span_s / h;
        [
            taylor_x[0],
            taylor_x[1] * r,
            taylor_x[2] * r * r,
            taylor_x[3] * r * r * r,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slopes_vanish_at_extrema_and_ends_and_follow_a_line() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [0.0, 1.0, 0.5, 1.0, 2.0];
        let p = Pchip::new(&t, &y);
        assert_eq!(p.slopes[0], 0.0);
        assert_eq!(p.slopes[1], 0.0, "a local maximum");
        assert_eq!(p.slopes[2], 0.0, "a local minimum");
        assert!(p.slopes[3] > 0.0 && p.slopes[3] <= 2.0 * 0.5);
        assert_eq!(p.slopes[4], 0.0);
        let line = [0.0, 0.5, 1.0, 1.5, 2.0];
        assert!((Pchip::new(&t, &line).slopes[2] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn taylor_matches_the_samples_and_holds_outside() {
        let t = [0.5, 1.0, 1.7];
        let y = [0.1, 0.4, -0.2];
        let p = Pchip::new(&t, &y);
        assert_eq!(p.piece(0.0), 0);
        assert_eq!(p.taylor(0, 0.0, 1.0), [0.1, 0.0, 0.0, 0.0]);
        assert_eq!(p.taylor(3, 9.0, 1.0), [-0.2, 0.0, 0.0, 0.0]);
        assert!((p.taylor(1, 1.0, 1.0)[0] - 0.4).abs() < 1e-15);
        assert!((p.taylor(2, 1.0, 1.0)[0] - 0.4).abs() < 1e-15);
        assert!((p.taylor(2, 1.7, 1.0)[0] + 0.2).abs() < 1e-15);
    }
}
