//! Speed and acceleration from a sampled angle: a steady-state Kalman filter on a
//! constant-acceleration model driven by white jerk.

use nalgebra::{Matrix3, RowVector3, Vector3};

use crate::params::EstimatorParams;

/// Estimated angle, speed and acceleration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Kinematics {
    /// Angle, rad.
    pub theta_rad: f64,
    /// Speed, rad/s.
    pub omega_rad_s: f64,
    /// Acceleration, rad/s^2.
    pub alpha_rad_s2: f64,
}

/// Steady-state Kalman filter for x = [theta, omega, alpha] with
/// x_{k+1} = F x_k + w (w from white jerk of density `jerk_psd`) and y = theta + v.
///
/// The gain is computed once at construction by iterating the Riccati equation to
/// convergence, so `update` is a fixed, allocation-free predict/correct.
#[derive(Clone, Debug)]
pub struct KalmanEstimator {
    f: Matrix3<f64>,
    gain: Vector3<f64>,
    x: Vector3<f64>,
}

impl KalmanEstimator {
    /// A filter for sample period `period_s`.
    pub fn new(params: &EstimatorParams, period_s: f64) -> Self {
        let t = period_s;
        let f = Matrix3::new(1.0, t, 0.5 * t * t, 0.0, 1.0, t, 0.0, 0.0, 1.0);
        let (t2, t3, t4, t5) = (t * t, t * t * t, t.powi(4), t.powi(5));
        let q = Matrix3::new(
            t5 / 20.0,
            t4 / 8.0,
            t3 / 6.0,
            t4 / 8.0,
            t3 / 3.0,
            t2 / 2.0,
            t3 / 6.0,
            t2 / 2.0,
            t,
        ) * params.jerk_psd;
        let h = RowVector3::new(1.0, 0.0, 0.0);
        let r = params.angle_noise_rad * params.angle_noise_rad;
        let mut p = q * 1.0e3;
        let mut gain = Vector3::zeros();
        for _ in 0..100_000 {
            let prior = f * p * f.transpose() + q;
            let s = (h * prior * h.transpose())[0] + r;
            let k = prior * h.transpose() / s;
            p = (Matrix3::identity() - k * h) * prior;
            let converged = (k - gain).amax() <= 1e-12 * k.amax();
            gain = k;
            if converged {
                break;
            }
        }
        Self {
            f,
            gain,
            x: Vector3::zeros(),
        }
    }

    /// The same predict/correct structure with its gains placing all three poles at
    /// exp(-2 pi `bandwidth_hz` T) (a critically damped alpha-beta-gamma tracker): a
    /// filter of that bandwidth, computed in closed form (no Riccati iteration), so it
    /// may be built on the control thread.
    pub fn critically_damped(bandwidth_hz: f64, period_s: f64) -> Self {
        let t = period_s;
        let f = Matrix3::new(1.0, t, 0.5 * t * t, 0.0, 1.0, t, 0.0, 0.0, 1.0);
        let p = (-2.0 * std::f64::consts::PI * bandwidth_hz * t).exp();
        // det(zI - (I - K H) F) = (z - p)^3 for K = [alpha, beta/T, gamma/(2 T^2)].
        let alpha = 1.0 - p * p * p;
        let beta = 1.5 * (1.0 - p).powi(2) * (1.0 + p);
        let gamma = 2.0 * (1.0 - p).powi(3);
        Self {
            f,
            gain: Vector3::new(alpha, beta / t, gamma / (2.0 * t * t)),
            x: Vector3::zeros(),
        }
    }

    /// Moves the estimate by `theta_rad` and `omega_rad_s` (the signal it follows was
    /// shifted by that much).
    pub fn shift(&mut self, theta_rad: f64, omega_rad_s: f64) {
        self.x[0] -= theta_rad;
        self.x[1] -= omega_rad_s;
    }

    /// Resets the estimate to rest at `theta_rad`.
    pub fn reset(&mut self, theta_rad: f64) {
        self.x = Vector3::new(theta_rad, 0.0, 0.0);
    }

    /// Feeds one angle sample and returns the corrected estimate.
    pub fn update(&mut self, theta_rad: f64) -> Kinematics {
        let prior = self.f * self.x;
        let innovation = theta_rad - prior[0];
        self.x = prior + self.gain * innovation;
        self.estimate()
    }

    /// The current estimate.
    pub fn estimate(&self) -> Kinematics {
        Kinematics {
            theta_rad: self.x[0],
            omega_rad_s: self.x[1],
            alpha_rad_s2: self.x[2],
        }
    }

    /// The steady-state gain (for documentation and tests).
    pub fn gain(&self) -> Vector3<f64> {
        self.gain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filter() -> KalmanEstimator {
        KalmanEstimator::new(&EstimatorParams::default(), 1e-3)
    }

    #[test]
    fn tracks_a_ramp_without_steady_error() {
        let mut kf = filter();
        let mut est = Kinematics::default();
        for k in 0..2000 {
            est = kf.update(0.5 * k as f64 * 1e-3);
        }
        assert!((est.omega_rad_s - 0.5).abs() < 1e-9, "{est:?}");
        assert!(est.alpha_rad_s2.abs() < 1e-6);
    }

    #[test]
    fn tracks_the_reference_sine_speed_closely() {
        // 20 deg at 1 Hz: peak speed 2.19 rad/s. Lag of the filter must be small.
        let mut kf = filter();
        let a = 20f64.to_radians();
        let w = 2.0 * std::f64::consts::PI;
        let mut worst: f64 = 0.0;
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let est = kf.update(a * (w * t).sin());
            if t > 1.0 {
                worst = worst.max((est.omega_rad_s - a * w * (w * t).cos()).abs());
            }
        }
        assert!(worst < 2e-3, "worst speed error {worst}");
    }

    #[test]
    fn quantised_angle_gives_bounded_speed_noise() {
        // 1e-4 rad quantisation of a slow ramp: speed noise must stay well below the
        // naive finite difference's 0.1 rad/s.
        let mut kf = filter();
        let mut worst: f64 = 0.0;
        for k in 0..5000 {
            let t = k as f64 * 1e-3;
            let y = (0.1 * t / 1e-4).round() * 1e-4;
            let est = kf.update(y);
            if t > 0.5 {
                worst = worst.max((est.omega_rad_s - 0.1).abs());
            }
        }
        assert!(worst < 0.05, "speed noise {worst}");
    }

    #[test]
    fn the_critically_damped_tracker_has_its_three_poles_where_asked() {
        let kf = KalmanEstimator::critically_damped(2.0, 1e-3);
        let a = (Matrix3::identity() - kf.gain * RowVector3::new(1.0, 0.0, 0.0)) * kf.f;
        let p = (-2.0 * std::f64::consts::PI * 2.0 * 1e-3f64).exp();
        // det(zI - A) = (z - p)^3: check the characteristic polynomial's coefficients.
        let c2 = -a.trace();
        let c0 = -a.determinant();
        assert!((c2 + 3.0 * p).abs() < 1e-9, "{c2}");
        assert!((c0 + p * p * p).abs() < 1e-9, "{c0}");
        for e in a.complex_eigenvalues().iter() {
            assert!((e.norm() - p).abs() < 1e-4, "{e}");
        }
    }

    #[test]
    fn gain_is_stable() {
        let kf = filter();
        let a = kf.f - kf.gain * RowVector3::new(1.0, 0.0, 0.0) * kf.f;
        let eig = a.complex_eigenvalues();
        assert!(eig.iter().all(|e| e.norm() < 1.0), "{eig:?}");
    }
}
