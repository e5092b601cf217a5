//! Periodic hip flexion/extension profile of level walking.

use std::f64::consts::TAU;

use crate::demand::{Demand, scan};
use crate::error::{at_least, cycle_fraction, in_open_closed};
use crate::{MAX_FREQUENCY_HZ, PathLimits, RefSample, Trajectory, TrajectoryError, domain_time};

/// Number of harmonics of the truncated Fourier series.
const HARMONICS: usize = 5;

/// Hip flexion (deg, flexion positive) at 0 %, 5 %, ..., 95 % of the gait cycle; the
/// table in [`Gait`]'s documentation. 0 % is initial contact of the instrumented leg.
const KEY_POINTS_DEG: [f64; 20] = [
    30.0, 29.0, 26.0, 22.0, 18.0, 13.5, 9.0, 4.5, 0.0, -6.0, -10.0, -8.0, 0.0, 9.0, 17.0, 24.0,
    30.0, 33.0, 32.0, 31.0,
];

/// Hip flexion/extension of level walking as a truncated Fourier series (mean plus 5
/// harmonics of the cycle), with analytic derivatives.
///
/// The coefficients are the least-squares fit of the series to these key points (deg,
/// flexion positive, 0 % = initial contact), hand-placed to follow the clinical ranges in
/// `plant-nominal.toml` (`[reference]`): about -10 deg peak extension near 50 % of the
/// cycle, about +33 deg peak flexion near 85 %, stance 0-60 %, swing 60-100 %.
///
/// | cycle % | 0  | 5  | 10 | 15 | 20 | 25   | 30 | 35  | 40 | 45 |
/// |---------|----|----|----|----|----|------|----|-----|----|----|
/// | deg     | 30 | 29 | 26 | 22 | 18 | 13.5 | 9  | 4.5 | 0  | -6 |
///
/// | cycle % | 50  | 55 | 60 | 65 | 70 | 75 | 80 | 85 | 90 | 95 |
/// |---------|-----|----|----|----|----|----|----|----|----|----|
/// | deg     | -10 | -8 | 0  | 9  | 17 | 24 | 30 | 33 | 32 | 31 |
///
/// The points are evenly spaced, so the normal equations are diagonal and the fit is the
/// truncated discrete Fourier transform; [`Gait::new`] computes it. The fitted curve has
/// mean 15.2 deg, stays within 0.25 deg of every key point, reaches its minimum of about
/// -10.2 deg at 51 % and its maximum of about 33.0 deg at 86 % of the cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct Gait {
    period_s: f64,
    omega_rad_s: f64,
    mean_rad: f64,
    cos_rad: [f64; HARMONICS],
    sin_rad: [f64; HARMONICS],
    /// How far into its cycle the gait is at `t = 0`, s (in `[0, period_s)`).
    phase_s: f64,
}

impl Gait {
    /// A gait cycle of `period_s` (at least 1/20 s) with the harmonics scaled about the mean
    /// by `scale` in (0, 2] (1 = the key points above).
    pub fn new(period_s: f64, scale: f64) -> Result<Self, TrajectoryError> {
        at_least("period_s", period_s, 1.0 / MAX_FREQUENCY_HZ)?;
        in_open_closed("scale", scale, 2.0)?;
        let n = KEY_POINTS_DEG.len() as f64;
        let mean_deg = KEY_POINTS_DEG.iter().sum::<f64>() / n;
        let mut cos_rad = [0.0; HARMONICS];
        let mut sin_rad = [0.0; HARMONICS];
        for (k, (a, b)) in cos_rad.iter_mut().zip(&mut sin_rad).enumerate() {
            let harmonic = (k + 1) as f64;
            let (mut sum_cos, mut sum_sin) = (0.0, 0.0);
            for (j, y) in KEY_POINTS_DEG.iter().enumerate() {
                let (s, c) = (TAU * harmonic * j as f64 / n).sin_cos();
                sum_cos += y * c;
                sum_sin += y * s;
            }
            *a = scale * (2.0 / n * sum_cos).to_radians();
            *b = scale * (2.0 / n * sum_sin).to_radians();
        }
        Ok(Self {
            period_s,
            omega_rad_s: TAU / period_s,
            mean_rad: mean_deg.to_radians(),
            cos_rad,
            sin_rad,
            phase_s: 0.0,
        })
    }

    /// This gait shifted by `phase` of a cycle, in `[0, 1)`: at `t` it is where the
    /// unshifted one is at `t + phase * period` (0.5: the other leg of a bilateral gait,
    /// which starts at 50 % of the cycle, near peak extension).
    pub fn with_phase(self, phase: f64) -> Result<Self, TrajectoryError> {
        let phase = cycle_fraction("phase", phase)?;
        Ok(Self {
            phase_s: phase * self.period_s,
            ..self
        })
    }
}

impl Gait {
    /// Upper bounds for `limits`: harmonic `h` of amplitude `c_h = |a_h + i b_h|` gives
    /// the k-th derivative at most `sum_h c_h (h w)^k`, and the peaks come from a scan of
    /// one period (it repeats) fine enough for these bounds (`crate::demand`): the
    /// highest harmonic is the fifth, so a few hundred samples per period suffice.
    pub(crate) fn demand(&self, limits: &PathLimits) -> Demand {
        let mut derivatives = [0.0; 4];
        for (k, (a, b)) in self.cos_rad.iter().zip(&self.sin_rad).enumerate() {
            let w = (k + 1) as f64 * self.omega_rad_s;
            let c = a.hypot(*b);
            for (j, d) in derivatives.iter_mut().enumerate() {
                *d += c * w.powi(j as i32 + 1);
            }
        }
        let [_, d2, d3, d4] = derivatives;
        let peaks = scan(
            |t| self.sample(t),
            (0.0, self.period_s),
            [d2, d3, d4],
            limits,
        );
        Demand { peaks, derivatives }
    }
}

impl Trajectory for Gait {
    fn sample(&self, t_s: f64) -> RefSample {
        let t_s = (domain_time(t_s) % self.period_s + self.phase_s) % self.period_s;
        let (s1, c1) = (self.omega_rad_s * t_s).sin_cos();
        let (mut s, mut c) = (s1, c1);
        let mut out = RefSample::at_rest(self.mean_rad);
        for (k, (a, b)) in self.cos_rad.iter().zip(&self.sin_rad).enumerate() {
            let w = (k + 1) as f64 * self.omega_rad_s;
            // a cos(wt) + b sin(wt) and its derivative divided by w.
            let p = a * c + b * s;
            let q = b * c - a * s;
            out.pos_rad += p;
            out.vel_rad_s += w * q;
            out.acc_rad_s2 -= w * w * p;
            out.jerk_rad_s3 -= w * w * w * q;
            // Angle addition: cos/sin of the next harmonic.
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        out
    }

    fn nominal_duration_s(&self) -> f64 {
        self.period_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_stays_close_to_every_key_point() {
        let gait = Gait::new(1.0, 1.0).unwrap();
        for (j, y) in KEY_POINTS_DEG.iter().enumerate() {
            let fitted = gait.sample(j as f64 * 0.05).pos_rad.to_degrees();
            assert!((fitted - y).abs() < 0.25, "{j}: {fitted} vs {y}");
        }
        assert!((gait.mean_rad.to_degrees() - 15.2).abs() < 1e-12);
    }

    #[test]
    fn fit_residual_is_orthogonal_to_the_basis() {
        // The least-squares condition: the residual at the key points is orthogonal to
        // every basis function.
        let gait = Gait::new(1.0, 1.0).unwrap();
        let n = KEY_POINTS_DEG.len() as f64;
        for k in 0..=HARMONICS {
            let (mut dot_cos, mut dot_sin) = (0.0, 0.0);
            for (j, y) in KEY_POINTS_DEG.iter().enumerate() {
                let phase = j as f64 / n;
                let r = y - gait.sample(phase).pos_rad.to_degrees();
                let (s, c) = (TAU * k as f64 * phase).sin_cos();
                dot_cos += r * c;
                dot_sin += r * s;
            }
            assert!(dot_cos.abs() < 1e-9 && dot_sin.abs() < 1e-9, "{k}");
        }
    }
}
