//! The mechanical equation in batch form: `J theta_dd = A1R P_L - B theta_dot -
//! g sin(theta) - T_ext`, divided by J, filtered by a triangular kernel so that nothing
//! is differentiated (as `ehs-control`'s online `mechanics.rs`, here centred: offline
//! the future is known). Angle and pressure are measured at the same instant, so the
//! dead time does not enter.
//!
//! For centre sample k and half-width w (h = w T), exactly:
//!
//! ```text
//! theta(k+w) - 2 theta(k) + theta(k-w) = int_{-h}^{h} (h - |s|) theta_dd(t_k + s) ds
//! int (h - |s|) theta_dot ds = int_0^h theta(t_k + s) ds - int_{-h}^0 theta(t_k + s) ds
//! ```
//!
//! and the other terms are weighted by the same kernel (trapezoid rule). Divided by h^2
//! every term reads as a mean acceleration, rad/s^2:
//! `y = a P_K - b w_K - c sin_K - d`, with a = A1R/J, b = B/J, c = g/J, d = T_ext/J.

use nalgebra::{DMatrix, DVector};

use super::estimate::Estimate;
use super::log::{Log, Segment};
use super::lsq::{self, Fit};

/// Half-width of the kernel, s (the excitation's highest line, 6 Hz, passes with 95 %
/// of its amplitude).
pub const KERNEL_HALF_WIDTH_S: f64 = 0.02;
/// Below this span of the measured angle the mechanics are not excited at all (a hold:
/// what varies is the sensor's noise, and a fit would explain noise), rad (1.1 deg).
pub const MIN_ANGLE_SPAN_RAD: f64 = 0.02;
/// Number of regression parameters: a, b, c, d.
const P: usize = 4;

/// The nominal mechanics the log is compared with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nominal {
    /// Displacement per radian A1R (geometry, never identified), m^3/rad.
    pub a1r_m3_rad: f64,
    /// Inertia, kg m^2.
    pub j_kg_m2: f64,
    /// Damping, N m s/rad.
    pub b_nm_s_rad: f64,
    /// Gravity torque amplitude, N m.
    pub gravity_torque_nm: f64,
}

/// What the mechanical equation gives.
#[derive(Clone, Debug, PartialEq)]
pub struct MechanicsResult {
    /// A1R/J (rad/s^2 per Pa), B/J (1/s), g/J (1/s^2).
    pub groups: [Estimate; 3],
    /// Constant external torque over J, T_ext/J, and its half-width, rad/s^2 (not
    /// written: the config has no key for it).
    pub offset_rad_s2: (f64, f64),
    /// The fit of the free parameters.
    pub fit: Fit,
}

/// Regressor rows `[P_K, -w_K, -sin_K, -1]` and outputs of one segment. The kernel sums
/// are trapezoid sums with their Euler-Maclaurin end and kink corrections (exact to
/// O(T^4)): the left side is exact, so an O(T^2) right side would bias the fit by about
/// (omega T)^2/12, 1e-3 at the hydraulic resonance.
fn segment_rows(seg: &Segment, w: usize, period_s: f64, phi: &mut Vec<f64>, y: &mut Vec<f64>) {
    let (th, pl) = (&seg.theta_rad, &seg.pl_pa);
    let norm = (w * w) as f64;
    let second = |x: &dyn Fn(usize) -> f64, k: usize| (x(k + w) - 2.0 * x(k) + x(k - w)) / 12.0;
    // Twice the period times the speed at m, from the central difference.
    let d = |m: usize| th[m + 1] - th[m - 1];
    for k in w + 1..seg.len().saturating_sub(w + 1) {
        let mut p_k = w as f64 * pl[k] + second(&|m| pl[m], k);
        let mut sin_k = w as f64 * th[k].sin() + second(&|m| th[m].sin(), k);
        let mut speed = 0.5 * (th[k + w] - th[k - w]) - (d(k + w) - 2.0 * d(k) + d(k - w)) / 24.0;
        for j in 1..w {
            let weight = (w - j) as f64;
            p_k += weight * (pl[k + j] + pl[k - j]);
            sin_k += weight * (th[k + j].sin() + th[k - j].sin());
            speed += th[k + j] - th[k - j];
        }
        y.push((th[k + w] - 2.0 * th[k] + th[k - w]) / (norm * period_s * period_s));
        phi.extend_from_slice(&[p_k / norm, -speed / (norm * period_s), -sin_k / norm, -1.0]);
    }
}

/// The regression of every segment (kernel half-width `w` samples).
pub fn regression(log: &Log, w: usize) -> (DMatrix<f64>, DVector<f64>) {
    let (mut phi, mut y) = (Vec::new(), Vec::new());
    for seg in &log.segments {
        segment_rows(seg, w, log.period_s, &mut phi, &mut y);
    }
    (
        DMatrix::from_row_slice(y.len(), P, &phi),
        DVector::from_vec(y),
    )
}

/// The affine parametrisation with the groups in `held` kept at their nominal
/// physical values: a held J fixes a; a held B or g ties b or c to a (b = B a / A1R).
fn parametrisation(nom: &Nominal, held: [bool; 3]) -> (DMatrix<f64>, DVector<f64>) {
    let physical = [nom.b_nm_s_rad, nom.gravity_torque_nm];
    let free_a = !held[0];
    let columns: Vec<usize> = (0..P)
        .filter(|&i| i == 3 || !held.get(i).copied().unwrap_or(false))
        .collect();
    let mut m = DMatrix::zeros(P, columns.len());
    let mut x0 = DVector::zeros(P);
    for (col, &i) in columns.iter().enumerate() {
        m[(i, col)] = 1.0;
    }
    if !free_a {
        x0[0] = nom.a1r_m3_rad / nom.j_kg_m2;
    }
    for (i, &value) in [1, 2].iter().zip(&physical) {
        if !held[*i] {
            continue;
        }
        if free_a {
            m[(*i, 0)] = value / nom.a1r_m3_rad;
        } else {
            x0[*i] = value / nom.j_kg_m2;
        }
    }
    (m, x0)
}

/// Peak-to-peak of the measured angle over all segments, rad.
pub fn angle_span_rad(log: &Log) -> f64 {
    let all = || {
        log.segments
            .iter()
            .flat_map(|s| s.theta_rad.iter().copied())
    };
    let max = all().fold(f64::NEG_INFINITY, f64::max);
    let min = all().fold(f64::INFINITY, f64::min);
    (max - min).max(0.0)
}

/// The groups of `fit`, each determined or not.
fn groups(fit: &Fit, nom: &Nominal, held: [bool; 3]) -> [Estimate; 3] {
    let names = [("A1R/J", "rad/(s^2 Pa)"), ("B/J", "1/s"), ("g/J", "1/s^2")];
    let nominal = [
        nom.a1r_m3_rad / nom.j_kg_m2,
        nom.b_nm_s_rad / nom.j_kg_m2,
        nom.gravity_torque_nm / nom.j_kg_m2,
    ];
    std::array::from_fn(|i| {
        let (name, unit) = names[i];
        if held[i] {
            let why = "not determined by the log (held at the config's value)".to_owned();
            Estimate::held(name, unit, nominal[i], why)
        } else {
            let positive = i < 2;
            Estimate::relative(
                name,
                unit,
                (fit.x[i], fit.half_width(i)),
                nominal[i],
                positive,
            )
        }
    })
}

/// Fits the mechanical equation; a group the log does not determine is held at the
/// config's value and the others refitted, the least determined first. None if the log
/// is too short for one kernel.
pub fn identify(log: &Log, nom: &Nominal) -> Option<MechanicsResult> {
    let w = ((KERNEL_HALF_WIDTH_S / log.period_s).round() as usize).max(2);
    let (phi, y) = regression(log, w);
    let span = angle_span_rad(log);
    let mut held = [span < MIN_ANGLE_SPAN_RAD; 3];
    loop {
        let (m, x0) = parametrisation(nom, held);
        let fit = lsq::solve_affine(&phi, &y, &m, &x0)?;
        let mut groups = groups(&fit, nom, held);
        if span < MIN_ANGLE_SPAN_RAD {
            let why = format!(
                "the angle spans {:.2} deg, less than {:.1} deg: nothing is excited",
                span.to_degrees(),
                MIN_ANGLE_SPAN_RAD.to_degrees()
            );
            groups = groups.map(|g| Estimate::held(g.name, g.unit, g.nominal, why.clone()));
        }
        let worst = (0..3)
            .filter(|&i| !held[i] && !groups[i].determined)
            .max_by(|&i, &j| {
                groups[i]
                    .relative_half_width()
                    .total_cmp(&groups[j].relative_half_width())
            });
        match worst {
            Some(i) => held[i] = true,
            None => {
                let offset = (fit.x[3], fit.half_width(3));
                return Some(MechanicsResult {
                    groups,
                    offset_rad_s2: offset,
                    fit,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::log::LogFormat;

    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A segment of `theta(t)` with the pressure the mechanics need for it, the angle
    /// measured with white noise of `noise_rad`.
    fn synthetic(
        nom: &Nominal,
        offset_nm: f64,
        noise_rad: f64,
        seconds: f64,
        theta: impl Fn(f64) -> (f64, f64, f64),
    ) -> Log {
        let period_s = 1e-3;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0, noise_rad).unwrap();
        let mut seg = Segment::default();
        for k in 0..(seconds / period_s) as usize {
            let t = k as f64 * period_s;
            let (th, om, al) = theta(t);
            let torque = nom.j_kg_m2 * al
                + nom.b_nm_s_rad * om
                + nom.gravity_torque_nm * th.sin()
                + offset_nm;
            seg.t_s.push(t);
            seg.theta_rad.push(th + noise.sample(&mut rng));
            seg.pl_pa.push(torque / nom.a1r_m3_rad);
            seg.current_a.push(0.0);
        }
        Log {
            path: "synthetic".into(),
            format: LogFormat::Sim,
            period_s,
            segments: vec![seg],
            rows: 0,
            skipped_rows: 0,
        }
    }

    fn rich(t: f64) -> (f64, f64, f64) {
        let tones = [(0.3, 0.3), (1.1, 0.08), (3.7, 0.02)];
        tones.iter().fold((0.2, 0.0, 0.0), |(a, b, c), &(f, amp)| {
            let w = 2.0 * std::f64::consts::PI * f;
            (
                a + amp * (w * t).sin(),
                b + amp * w * (w * t).cos(),
                c - amp * w * w * (w * t).sin(),
            )
        })
    }

    const TRUE: Nominal = Nominal {
        a1r_m3_rad: 1.178e-5,
        j_kg_m2: 1.2,
        b_nm_s_rad: 4.25,
        gravity_torque_nm: 18.8,
    };

    #[test]
    fn with_noise_the_intervals_hold_the_truth() {
        let log = synthetic(&TRUE, 0.0, 1e-4, 10.0, rich);
        let r = identify(&log, &TRUE).unwrap();
        let want = [TRUE.a1r_m3_rad / 1.2, 4.25 / 1.2, 18.8 / 1.2];
        for (g, w) in r.groups.iter().zip(want) {
            assert!(
                g.determined && (g.value - w).abs() <= g.half_width,
                "{g} vs {w}"
            );
            assert!(g.relative_half_width() < 0.02, "{g}");
        }
    }

    #[test]
    fn recovers_the_mechanics_of_a_rich_motion() {
        let nominal = Nominal {
            j_kg_m2: 1.0,
            b_nm_s_rad: 5.0,
            gravity_torque_nm: 23.5,
            ..TRUE
        };
        let log = synthetic(&TRUE, 0.5, 0.0, 10.0, rich);
        let r = identify(&log, &nominal).unwrap();
        let want = [TRUE.a1r_m3_rad / 1.2, 4.25 / 1.2, 18.8 / 1.2];
        for (g, w) in r.groups.iter().zip(want) {
            assert!(g.determined, "{g}");
            assert!((g.value / w - 1.0).abs() < 1e-4, "{g} vs {w}");
        }
        assert!(
            (r.offset_rad_s2.0 - 0.5 / 1.2).abs() < 1e-3,
            "{:?}",
            r.offset_rad_s2
        );
    }

    #[test]
    fn a_single_small_sine_cannot_separate_inertia_from_gravity() {
        let log = synthetic(&TRUE, 0.0, 1e-4, 10.0, |t| {
            let w = 2.0 * std::f64::consts::PI;
            (
                0.2 + 0.01 * (w * t).sin(),
                0.01 * w * (w * t).cos(),
                -0.01 * w * w * (w * t).sin(),
            )
        });
        let r = identify(&log, &TRUE).unwrap();
        assert!(r.groups.iter().any(|g| !g.determined), "{:?}", r.groups);
    }

    #[test]
    fn a_hold_determines_nothing() {
        let log = synthetic(&TRUE, 0.0, 1e-4, 5.0, |_| (0.2, 0.0, 0.0));
        let r = identify(&log, &TRUE).unwrap();
        assert!(r.groups.iter().all(|g| !g.determined), "{:?}", r.groups);
    }
}
