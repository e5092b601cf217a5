//! The Smith predictor's correction, the gap between what was measured and what the
//! model said one dead time ago, as the law receives it: as measured (the paper's
//! predictor), or smoothed to a bandwidth so that sensor noise and quantisation stay out
//! of the valve command.

use crate::estimator::KalmanEstimator;
use crate::params::{EstimatorParams, PredictorParams};

/// The correction the law receives (angle rad, speed rad/s, acceleration rad/s^2).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gap {
    /// Angle, rad.
    pub theta_rad: f64,
    /// Speed, rad/s.
    pub omega_rad_s: f64,
    /// Acceleration, rad/s^2.
    pub alpha_rad_s2: f64,
}

/// Cut-off of the stage after the smoothing tracker, relative to its bandwidth: the
/// tracker's estimate passes a little white noise straight through, which this removes.
const POST_FILTER_RATIO: f64 = 5.0;

/// Speed (and smoothing) of the angle correction.
#[derive(Clone, Debug)]
pub struct CorrectionFilter {
    tracker: KalmanEstimator,
    /// Smoothing on: first-order gains of the post stage and the pressure correction.
    smooth: Option<(f64, f64)>,
    post: Gap,
    pl_pa: f64,
}

impl CorrectionFilter {
    /// The filter for `options.correction_hz` (0: the angle gap as measured, its speed
    /// from the measurement estimator `estimator`). Computes its gains in closed form,
    /// so it may be built on the control thread.
    pub fn new(options: &PredictorParams, estimator: &EstimatorParams, period_s: f64) -> Self {
        let hz = options.correction_hz;
        if hz > 0.0 {
            Self {
                tracker: KalmanEstimator::critically_damped(hz, period_s),
                smooth: Some((
                    low_pass_gain(hz * POST_FILTER_RATIO, period_s),
                    low_pass_gain(hz, period_s),
                )),
                post: Gap::default(),
                pl_pa: 0.0,
            }
        } else {
            Self {
                tracker: KalmanEstimator::new(estimator, period_s),
                smooth: None,
                post: Gap::default(),
                pl_pa: 0.0,
            }
        }
    }

    /// Starts from a zero gap.
    pub fn reset(&mut self) {
        self.tracker.reset(0.0);
        self.post = Gap::default();
        self.pl_pa = 0.0;
    }

    /// Removes `moved` from the correction: the model took it over (re-anchoring), so
    /// the gap measured from now on is that much smaller.
    pub fn shift(&mut self, moved: &ehs_model::PlantState) {
        self.tracker.shift(moved.theta_rad, moved.omega_rad_s);
        self.post.theta_rad -= moved.theta_rad;
        self.post.omega_rad_s -= moved.omega_rad_s;
        self.pl_pa -= moved.pl_pa;
    }

    /// Feeds the measured angle gap (rad) and returns the correction.
    pub fn angle(&mut self, gap_rad: f64) -> Gap {
        let k = self.tracker.update(gap_rad);
        match self.smooth {
            Some((post, _)) => {
                self.post.theta_rad += post * (k.theta_rad - self.post.theta_rad);
                self.post.omega_rad_s += post * (k.omega_rad_s - self.post.omega_rad_s);
                self.post.alpha_rad_s2 = k.alpha_rad_s2;
                self.post
            }
            None => Gap {
                theta_rad: gap_rad,
                omega_rad_s: k.omega_rad_s,
                alpha_rad_s2: k.alpha_rad_s2,
            },
        }
    }

    /// Feeds the measured load-pressure gap (Pa) and returns the correction.
    pub fn pressure(&mut self, gap_pa: f64) -> f64 {
        match self.smooth {
            Some((_, gain)) => {
                self.pl_pa += gain * (gap_pa - self.pl_pa);
                self.pl_pa
            }
            None => gap_pa,
        }
    }
}

/// Discrete first-order low-pass gain for cut-off `hz` at period `period_s`.
pub fn low_pass_gain(hz: f64, period_s: f64) -> f64 {
    1.0 - (-2.0 * std::f64::consts::PI * hz * period_s).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn smooth(hz: f64) -> CorrectionFilter {
        let options = PredictorParams {
            correction_hz: hz,
            ..PredictorParams::default()
        };
        CorrectionFilter::new(&options, &EstimatorParams::default(), 1e-3)
    }

    #[test]
    fn plain_passes_the_gap_as_measured() {
        let mut f = smooth(0.0);
        assert_eq!(f.angle(0.01).theta_rad, 0.01);
        assert_eq!(f.pressure(5.0e3), 5.0e3);
    }

    #[test]
    fn smoothing_follows_a_ramp_without_lag_in_its_speed_and_damps_noise() {
        let mut f = smooth(2.0);
        let mut g = Gap::default();
        for k in 0..5000 {
            g = f.angle(0.01 * f64::from(k) * 1e-3);
        }
        assert!((g.omega_rad_s - 0.01).abs() < 1e-6, "{g:?}");
        // Alternating +-1e-3 rad (the worst noise at 1 kHz) comes out below 1e-6 rad.
        let mut f = smooth(2.0);
        let mut worst = 0.0f64;
        for k in 0..5000 {
            let x = if k % 2 == 0 { 1e-3 } else { -1e-3 };
            let g = f.angle(x);
            if k > 1000 {
                worst = worst.max(g.theta_rad.abs());
            }
        }
        assert!(worst < 1e-6, "{worst}");
        // A pressure step settles to it.
        let mut f = smooth(2.0);
        let mut p = 0.0;
        for _ in 0..2000 {
            p = f.pressure(1.0e4);
        }
        assert!((p - 1.0e4).abs() < 1.0, "{p}");
    }
}
