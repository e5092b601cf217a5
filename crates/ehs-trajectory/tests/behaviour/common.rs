//! Shared checks: derivatives against finite differences, continuity, temporary files.

use std::path::PathBuf;

use ehs_trajectory::{RefSample, Trajectory};

/// Step for the central differences; small enough that a jump in the 4th derivative at a
/// boundary contributes well under the tolerance.
pub const H: f64 = 1e-6;

fn components(s: &RefSample) -> [f64; 4] {
    [s.pos_rad, s.vel_rad_s, s.acc_rad_s2, s.jerk_rad_s3]
}

/// Checks vel, acc and jerk against central differences of pos, vel and acc at every time
/// (each `>= H`). The tolerance for each derivative is `rel` times its peak magnitude over
/// `times`, plus 1e-9.
pub fn assert_derivatives_match(traj: &dyn Trajectory, times: &[f64], rel: f64) {
    let mut peak = [0.0_f64; 4];
    for &t in times {
        for (p, v) in peak.iter_mut().zip(components(&traj.sample(t))) {
            *p = p.max(v.abs());
        }
    }
    for &t in times {
        assert!(t >= H, "finite differences need t >= {H}, got {t}");
        let below = components(&traj.sample(t - H));
        let here = components(&traj.sample(t));
        let above = components(&traj.sample(t + H));
        for k in 1..4 {
            let fd = (above[k - 1] - below[k - 1]) / (2.0 * H);
            let tol = rel * peak[k] + 1e-9;
            assert!(
                (fd - here[k]).abs() <= tol,
                "t = {t}: derivative {k} is {}, central difference {fd} (tol {tol})",
                here[k]
            );
        }
    }
}

/// Jump of pos, vel, acc and jerk at `t`: the difference of the one-sided limits, each
/// estimated by linear extrapolation from two samples 1e-7 s and 2e-7 s away, so that
/// a continuous but steep signal shows (almost) no jump.
pub fn jumps_at(traj: &dyn Trajectory, t: f64) -> [f64; 4] {
    const E: f64 = 1e-7;
    let at = |dt: f64| components(&traj.sample(t + dt));
    let (l1, l2, r1, r2) = (at(-E), at(-2.0 * E), at(E), at(2.0 * E));
    [0, 1, 2, 3].map(|k| ((2.0 * r1[k] - r2[k]) - (2.0 * l1[k] - l2[k])).abs())
}

/// Asserts that pos, vel, acc and jerk are continuous at `t`: each jump is below 1e-6 of
/// that quantity's peak magnitude over `window` (plus 1e-12).
pub fn assert_continuous_to_jerk(traj: &dyn Trajectory, t: f64, window: (f64, f64)) {
    let mut peak = [0.0_f64; 4];
    for s in grid(window.0, window.1, 2000) {
        for (p, v) in peak.iter_mut().zip(components(&traj.sample(s))) {
            *p = p.max(v.abs());
        }
    }
    let jumps = jumps_at(traj, t);
    for k in 0..4 {
        assert!(
            jumps[k] <= 1e-6 * peak[k] + 1e-12,
            "t = {t}: jumps {jumps:?}, peaks {peak:?}"
        );
    }
}

/// `n + 1` evenly spaced times from `start` to `end`.
pub fn grid(start: f64, end: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|i| start + (end - start) * i as f64 / n as f64)
        .collect()
}

/// A file in the system temp directory, removed on drop.
pub struct TempFile(pub PathBuf);

impl TempFile {
    /// Writes `contents` to a fresh file whose name ends with `name`.
    pub fn new(name: &str, contents: &str) -> Self {
        let path =
            std::env::temp_dir().join(format!("ehs-trajectory-{}-{name}", std::process::id()));
        std::fs::write(&path, contents).unwrap();
        Self(path)
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}
