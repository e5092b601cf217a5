//! What a trajectory demands of the joint, bounded from above, and the checks against
//! [`PathLimits`]: of the path itself, and of the blend into it from any angle in the band.
//!
//! Where no closed form exists the bound is a scan plus what can hide between its samples:
//! at an interior extremum `t*` of a quantity `q` (angle, speed or acceleration) `q'(t*)
//! = 0`, so the nearest sample `s`, `|s - t*| <= h / 2`, is within `sup |q''| h^2 / 8` of
//! it (Taylor's theorem with the integral remainder; `q''` may step, as the septic's
//! fourth derivative does at its ends). Ends of a scan are samples. The scan step comes
//! from an upper bound of `q''` (the trajectory's bandwidth: `|q''| <= omega^2 |q|` for a
//! sine of `omega`), so that this margin is at most [`SCAN_TOLERANCE`] of the limit.

use crate::blend::blended;
use crate::limits::{BeyondLimits, PathLimit, Peaks};
use crate::{PathLimits, RefSample, Shape, Trajectory};

/// What may hide between the samples of a scan, as a fraction of the limit it is checked
/// against (of the band's width for angles).
const SCAN_TOLERANCE: f64 = 1e-4;
/// Fewest samples of a scan.
const MIN_SCAN_SAMPLES: usize = 64;
/// Most samples of a scan (a blend over hours): beyond, the step and its margin grow,
/// the bound stays an upper bound.
const MAX_SCAN_SAMPLES: usize = 1 << 21;
/// Relative rounding allowed when a demand is compared with its limit (of the limit, or
/// of 1 where the limit is smaller).
const ROUNDING: f64 = 1e-9;

/// Upper bounds of what a trajectory demands over its whole length.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Demand {
    /// Angle range, largest |speed| and |acceleration|, and where: exact from a closed form,
    /// or a scan widened by what can hide between its samples.
    pub(crate) peaks: Peaks,
    /// Upper bounds of |theta'|, |theta''|, |theta'''| and |theta''''| (the last two set
    /// the scan steps and their margins).
    pub(crate) derivatives: [f64; 4],
}

/// A limit exceeded: by what and when (`None` for an angle).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Excess {
    limit: PathLimit,
    demand: f64,
    bound: f64,
    at_s: Option<f64>,
}

impl Excess {
    /// Which limit.
    pub(crate) fn limit(&self) -> PathLimit {
        self.limit
    }

    /// The refusal: `what` exceeds it, change `key`.
    pub(crate) fn named(self, key: &'static str, what: impl Into<String>) -> BeyondLimits {
        BeyondLimits {
            key,
            what: what.into(),
            limit: self.limit,
            demand: self.demand,
            bound: self.bound,
            at_s: self.at_s,
        }
    }
}

/// Whether `demand` exceeds `limit`'s value in `limits` (beyond rounding); NaN does.
fn exceeds(limit: PathLimit, demand: f64, limits: &PathLimits) -> bool {
    let bound = limit.of(limits);
    let slack = ROUNDING * bound.abs().max(1.0);
    demand.is_nan()
        || match limit {
            PathLimit::AngleMin => demand < bound - slack,
            _ => demand > bound + slack,
        }
}

/// The excess of `demand` over `limit`, if any.
fn excess(limit: PathLimit, demand: f64, at_s: Option<f64>, limits: &PathLimits) -> Option<Excess> {
    exceeds(limit, demand, limits).then(|| Excess {
        limit,
        demand,
        bound: limit.of(limits),
        at_s,
    })
}

/// The first limit the angle range `min_rad..=max_rad` leaves: the band's low end first.
pub(crate) fn angle_excess(min_rad: f64, max_rad: f64, limits: &PathLimits) -> Option<Excess> {
    excess(PathLimit::AngleMin, min_rad, None, limits)
        .or_else(|| excess(PathLimit::AngleMax, max_rad, None, limits))
}

/// The speed or acceleration of `peaks` beyond the limits, speed first.
pub(crate) fn motion_excess(peaks: &Peaks, limits: &PathLimits) -> Option<Excess> {
    excess(
        PathLimit::Velocity,
        peaks.velocity_rad_s,
        Some(peaks.velocity_at_s),
        limits,
    )
    .or_else(|| {
        excess(
            PathLimit::Acceleration,
            peaks.acceleration_rad_s2,
            Some(peaks.acceleration_at_s),
            limits,
        )
    })
}

/// The first limit `peaks` exceed: angle band, then speed, then acceleration.
pub(crate) fn path_excess(peaks: &Peaks, limits: &PathLimits) -> Option<Excess> {
    angle_excess(peaks.angle_min_rad, peaks.angle_max_rad, limits)
        .or_else(|| motion_excess(peaks, limits))
}

/// Upper bounds of what `sample` demands over `[start_s, end_s]` (`end_s > start_s`),
/// given `higher`, upper bounds of |theta''|, |theta'''| and |theta''''| there: a scan
/// whose step keeps each margin (module documentation) within [`SCAN_TOLERANCE`] of its
/// limit in `limits`, widened by that margin.
pub(crate) fn scan(
    sample: impl Fn(f64) -> RefSample,
    (start_s, end_s): (f64, f64),
    higher: [f64; 3],
    limits: &PathLimits,
) -> Peaks {
    let span_s = end_s - start_s;
    let tolerances = [
        limits.angle_max_rad - limits.angle_min_rad,
        limits.velocity_max_rad_s,
        limits.acceleration_max_rad_s2,
    ]
    .map(|limit| SCAN_TOLERANCE * limit);
    let mut step_s = span_s / MIN_SCAN_SAMPLES as f64;
    for (bound, tolerance) in higher.iter().zip(tolerances) {
        if *bound > 0.0 {
            step_s = step_s.min((8.0 * tolerance / bound).sqrt());
        }
    }
    let n = ((span_s / step_s).ceil() as usize).clamp(MIN_SCAN_SAMPLES, MAX_SCAN_SAMPLES);
    let step_s = span_s / n as f64;
    let mut peaks = Peaks::empty();
    for i in 0..=n {
        let t = if i == n {
            end_s
        } else {
            start_s + i as f64 * step_s
        };
        let r = sample(t);
        peaks.include_angle(r.pos_rad);
        peaks.include_velocity(r.vel_rad_s, t);
        peaks.include_acceleration(r.acc_rad_s2, t);
    }
    widen(&mut peaks, step_s, higher);
    peaks
}

/// Widens the peaks of a scan every `step_s` by what can hide between its samples, given
/// upper bounds of |theta''|, |theta'''| and |theta''''|.
pub(crate) fn widen(peaks: &mut Peaks, step_s: f64, higher: [f64; 3]) {
    let [angle, velocity, acceleration] = higher.map(|bound| bound * step_s * step_s / 8.0);
    peaks.angle_min_rad -= angle;
    peaks.angle_max_rad += angle;
    peaks.velocity_rad_s += velocity;
    peaks.acceleration_rad_s2 += acceleration;
}

/// Upper bounds of `|(w g)^(n)|` for n = 0..=4 (Leibniz's rule), given upper bounds of
/// `|w^(j)|` and `|g^(j)|` for j = 0..=4.
pub(crate) fn product_bounds(w: [f64; 5], g: [f64; 5]) -> [f64; 5] {
    const BINOMIAL: [[f64; 5]; 5] = [
        [1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0, 0.0],
        [1.0, 3.0, 3.0, 1.0, 0.0],
        [1.0, 4.0, 6.0, 4.0, 1.0],
    ];
    std::array::from_fn(|n| (0..=n).map(|j| BINOMIAL[n][j] * w[j] * g[n - j]).sum())
}

/// Upper bounds of `|w^(j)|`, j = 0..=4, for the septic weight over `duration_s`.
pub(crate) fn septic_weight_bounds(duration_s: f64) -> [f64; 5] {
    let s = Shape::Septic.derivative_peaks();
    std::array::from_fn(|j| s[j] / duration_s.powi(j as i32))
}

/// The first excess of speed or acceleration of the blend over `blend_s` into `path`
/// (what it demands is `demand`) from an angle in the band of `limits`, with that angle.
///
/// The blend is `from + w (r - from)`. For each `t` its k-th derivative (k >= 1) is
/// affine in `from`, `w^(k) (r - from) + ...`, so its largest magnitude over a band of
/// start angles is at one of the band's ends: those two blends are scanned over
/// `[0, blend_s]` (from `blend_s` on the blend is the path). Its angle is between `from`
/// and `r(t)`, so it stays in the band when both do: nothing to scan.
pub(crate) fn blend_excess(
    path: &dyn Trajectory,
    demand: &Demand,
    blend_s: f64,
    limits: &PathLimits,
) -> Option<(f64, Excess)> {
    let weight = septic_weight_bounds(blend_s);
    let inv_blend_s = 1.0 / blend_s;
    let peaks = &demand.peaks;
    [limits.angle_min_rad, limits.angle_max_rad]
        .into_iter()
        .find_map(|from_rad| {
            let gap_rad = (peaks.angle_max_rad - from_rad)
                .abs()
                .max((peaks.angle_min_rad - from_rad).abs());
            let [d1, d2, d3, d4] = demand.derivatives;
            let bounds = product_bounds(weight, [gap_rad, d1, d2, d3, d4]);
            let sample = |t: f64| blended(from_rad, inv_blend_s, path.sample(t), t);
            let scanned = scan(
                sample,
                (0.0, blend_s),
                [bounds[2], bounds[3], bounds[4]],
                limits,
            );
            motion_excess(&scanned, limits).map(|e| (from_rad, e))
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Sine;

    #[test]
    fn a_scan_bounds_the_true_peaks_within_its_tolerance() {
        // 1 rad at 3 Hz: speed 6 pi, acceleration 36 pi^2, exactly.
        let sine = Sine::new(0.0, 1.0, 3.0).unwrap();
        let w = 6.0 * std::f64::consts::PI;
        let limits = PathLimits {
            velocity_max_rad_s: 20.0,
            acceleration_max_rad_s2: 400.0,
            ..PathLimits::default()
        };
        let p = scan(
            |t| sine.sample(t),
            (0.0, 0.37),
            [w * w, w * w * w, w * w * w * w],
            &limits,
        );
        for (bound, exact, limit) in [
            (p.angle_max_rad, 1.0, 2.0 * limits.angle_max_rad),
            (-p.angle_min_rad, 1.0, 2.0 * limits.angle_max_rad),
            (p.velocity_rad_s, w, limits.velocity_max_rad_s),
            (p.acceleration_rad_s2, w * w, limits.acceleration_max_rad_s2),
        ] {
            assert!(bound >= exact, "{bound} < {exact}");
            assert!(
                bound - exact <= SCAN_TOLERANCE * limit,
                "{bound} vs {exact}"
            );
        }
    }

    #[test]
    fn product_bounds_follow_leibniz() {
        // (w g)'' = w'' g + 2 w' g' + w g''.
        let b = product_bounds([1.0, 2.0, 3.0, 4.0, 5.0], [10.0, 20.0, 30.0, 40.0, 50.0]);
        assert_eq!(b[0], 10.0);
        assert_eq!(b[2], 3.0 * 10.0 + 2.0 * 2.0 * 20.0 + 30.0);
        assert_eq!(
            b[4],
            5.0 * 10.0 + 4.0 * 4.0 * 20.0 + 6.0 * 3.0 * 30.0 + 4.0 * 2.0 * 40.0 + 50.0
        );
    }
}
