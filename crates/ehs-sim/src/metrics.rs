//! Figures of merit of one run (errors are of the true plant angle, not of the delayed
//! measurement).

use ehs_telemetry::finite;
use serde::Serialize;

use crate::closed_loop::{Outcome, Sample};

/// Time after which RMS and peak errors are taken, s (the start-up transient is excluded).
pub const SETTLE_IN_S: f64 = 1.0;
/// Fraction of the current limit counted as "at the limit".
const AT_LIMIT: f64 = 0.999;
/// At the limit for more than this fraction of the evaluated time: not stable.
const MAX_SATURATED_FRACTION: f64 = 0.02;
/// Settling band, fraction of the step size.
const SETTLING_BAND: f64 = 0.02;

/// The figures of merit, as written to `metrics.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metrics {
    /// RMS of (theta - theta_ref) over t >= 1 s, deg.
    pub rmse_deg: Option<f64>,
    /// Peak |theta - theta_ref| over t >= 1 s, deg.
    pub max_abs_err_deg: Option<f64>,
    /// Steps: the largest |mean error| over the last 10 % (>= 0.1 s) of each hold; other
    /// trajectories: the peak |error| over the last second, deg.
    pub steady_state_err_deg: Option<f64>,
    /// Steps only: the largest overshoot beyond a target, % of that step's size.
    pub overshoot_pct: Option<f64>,
    /// Steps only: the longest 10-90 % rise time, s.
    pub rise_time_s: Option<f64>,
    /// Steps only: the longest time from a step's start until the angle stays within
    /// 2 % of the step size (null if some step never settles), s.
    pub settling_time_s: Option<f64>,
    /// Total variation of the current command, sum |u_k - u_(k-1)|, A (a chattering measure).
    pub control_tv: f64,
    /// Peak |current command|, A.
    pub max_abs_current_a: f64,
    /// Share of the evaluated time (t >= 1 s) with the current at its limit, %.
    pub saturated_pct: f64,
    /// The run completed with finite, bounded states, its peak error stayed within the
    /// tracking-error trip, and the current sat at its limit for at most 2 % of the time.
    pub stable: bool,
}

/// What a run must stay within to count as stable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// The valve's current limit, A.
    pub current_limit_a: f64,
    /// The tracking-error trip (`[safety] tracking_error_max_deg`), deg.
    pub tracking_error_max_deg: f64,
}

/// Computes the metrics of `samples`; `steps` selects the step-response figures.
pub fn compute(samples: &[Sample], outcome: Outcome, bounds: Bounds, steps: bool) -> Metrics {
    let period = match samples {
        [a, b, ..] => b.t_s - a.t_s,
        _ => 1.0e-3,
    };
    let late: Vec<&Sample> = samples.iter().filter(|s| s.t_s >= SETTLE_IN_S).collect();
    let err_deg = |s: &Sample| (s.theta_true_rad - s.ref_rad).to_degrees();
    let (rmse, max_err) = if late.is_empty() {
        (None, None)
    } else {
        let sq: f64 = late.iter().map(|s| err_deg(s).powi(2)).sum();
        let peak = late.iter().map(|s| err_deg(s).abs()).fold(0.0, f64::max);
        (finite((sq / late.len() as f64).sqrt()), finite(peak))
    };

    let control_tv = samples
        .windows(2)
        .map(|w| (w[1].current_a - w[0].current_a).abs())
        .sum();
    let max_abs_current_a = samples
        .iter()
        .map(|s| s.current_a.abs())
        .fold(0.0, f64::max);

    let at_limit = |s: &Sample| s.current_a.abs() >= AT_LIMIT * bounds.current_limit_a;
    let saturated = late.iter().filter(|s| at_limit(s)).count();
    let saturated_fraction = if late.is_empty() {
        0.0
    } else {
        saturated as f64 / late.len() as f64
    };
    let within_trip = max_err.is_some_and(|e| e <= bounds.tracking_error_max_deg);
    let stable = outcome == Outcome::Completed
        && saturated_fraction <= MAX_SATURATED_FRACTION
        && within_trip
        && rmse.is_some();

    let mut m = Metrics {
        rmse_deg: rmse,
        max_abs_err_deg: max_err,
        steady_state_err_deg: None,
        overshoot_pct: None,
        rise_time_s: None,
        settling_time_s: None,
        control_tv,
        max_abs_current_a,
        saturated_pct: 100.0 * saturated_fraction,
        stable,
    };
    if steps {
        step_figures(samples, period, &mut m);
    } else if let Some(last) = samples.last() {
        let tail = samples.iter().filter(|s| s.t_s > last.t_s - 1.0);
        m.steady_state_err_deg = finite(tail.map(|s| err_deg(s).abs()).fold(0.0, f64::max));
    }
    m
}

/// A hold of the reference: samples [begin, end) at a constant value.
struct Hold {
    begin: usize,
    end: usize,
    value: f64,
}

/// Maximal runs where the reference does not move.
fn holds(samples: &[Sample]) -> Vec<Hold> {
    let mut out = Vec::new();
    let mut begin = 0;
    for i in 1..=samples.len() {
        let moved =
            i == samples.len() || (samples[i].ref_rad - samples[i - 1].ref_rad).abs() > 1e-12;
        if moved {
            if i - begin >= 2 {
                out.push(Hold {
                    begin,
                    end: i,
                    value: samples[begin].ref_rad,
                });
            }
            begin = i;
        }
    }
    out
}

fn step_figures(samples: &[Sample], period: f64, m: &mut Metrics) {
    let holds = holds(samples);
    let (mut overshoot, mut rise, mut settle, mut sse) = (0.0f64, 0.0f64, Some(0.0f64), 0.0f64);
    let mut any = false;
    for pair in holds.windows(2) {
        let (before, hold) = (&pair[0], &pair[1]);
        let size = hold.value - before.value;
        if size.abs() < 1e-6 {
            continue;
        }
        any = true;
        let start = before.end;
        let span = &samples[start..hold.end];
        let t0 = samples[start].t_s;
        let progress = |s: &Sample| (s.theta_true_rad - before.value) / size;
        let over = span.iter().map(|s| progress(s) - 1.0).fold(0.0, f64::max);
        overshoot = overshoot.max(100.0 * over);
        let t10 = span.iter().find(|s| progress(s) >= 0.1).map(|s| s.t_s);
        let t90 = span.iter().find(|s| progress(s) >= 0.9).map(|s| s.t_s);
        match (t10, t90) {
            (Some(a), Some(b)) => rise = rise.max(b - a),
            _ => rise = f64::INFINITY,
        }
        let band = SETTLING_BAND * size.abs();
        let last_out = span
            .iter()
            .rposition(|s| (s.theta_true_rad - hold.value).abs() > band);
        settle = match (settle, last_out) {
            (Some(best), Some(i)) if i + 1 < span.len() => Some(best.max(span[i + 1].t_s - t0)),
            (Some(best), None) => Some(best),
            _ => None,
        };
        let tail_len = ((0.1 * (hold.end - hold.begin) as f64).max(0.1 / period) as usize)
            .min(hold.end - hold.begin);
        let tail = &samples[hold.end - tail_len..hold.end];
        let mean = tail
            .iter()
            .map(|s| s.theta_true_rad - hold.value)
            .sum::<f64>()
            / tail_len as f64;
        sse = sse.max(mean.abs().to_degrees());
    }
    if any {
        m.overshoot_pct = finite(overshoot);
        m.rise_time_s = finite(rise);
        m.settling_time_s = settle.and_then(finite);
        m.steady_state_err_deg = finite(sse);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BOUNDS: Bounds = Bounds {
        current_limit_a: 0.01,
        tracking_error_max_deg: 10.0,
    };

    fn sample(t: f64, r: f64, y: f64, u: f64) -> Sample {
        Sample {
            t_s: t,
            ref_rad: r,
            theta_true_rad: y,
            current_a: u,
            ..Sample::default()
        }
    }

    #[test]
    fn perfect_tracking_has_zero_error() {
        let s: Vec<_> = (0..3000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                sample(t, t.sin(), t.sin(), 0.0)
            })
            .collect();
        let m = compute(&s, Outcome::Completed, BOUNDS, false);
        assert_eq!(m.rmse_deg, Some(0.0));
        assert!(m.stable);
        assert_eq!(m.overshoot_pct, None);
    }

    #[test]
    fn constant_error_gives_its_rms_and_peak() {
        let s: Vec<_> = (0..3000)
            .map(|k| sample(k as f64 * 1e-3, 0.0, 0.01, 0.001))
            .collect();
        let m = compute(&s, Outcome::Completed, BOUNDS, false);
        let e = 0.01f64.to_degrees();
        assert!((m.rmse_deg.unwrap() - e).abs() < 1e-12);
        assert!((m.max_abs_err_deg.unwrap() - e).abs() < 1e-12);
        assert_eq!(m.max_abs_current_a, 0.001);
    }

    #[test]
    fn an_error_past_the_trip_or_saturation_over_2_pct_is_unstable() {
        let run = |err: f64, saturated_every: usize| {
            let s: Vec<_> = (0..3000)
                .map(|k| {
                    let u = if k % saturated_every == 0 { 0.01 } else { 0.0 };
                    sample(k as f64 * 1e-3, 0.0, err, u)
                })
                .collect();
            compute(&s, Outcome::Completed, BOUNDS, false)
        };
        assert!(run(0.1, 100).stable, "1 % saturated, 5.7 deg error");
        assert!(
            !run(0.2, 100).stable,
            "11.5 deg error is past the 10 deg trip"
        );
        let m = run(0.0, 25);
        assert!((m.saturated_pct - 4.0).abs() < 0.1, "{}", m.saturated_pct);
        assert!(!m.stable, "4 % saturated");
    }

    #[test]
    fn persistent_saturation_is_unstable() {
        let s: Vec<_> = (0..3000)
            .map(|k| {
                sample(
                    k as f64 * 1e-3,
                    0.0,
                    0.0,
                    if k % 2 == 0 { 0.01 } else { -0.01 },
                )
            })
            .collect();
        let m = compute(&s, Outcome::Completed, BOUNDS, false);
        assert!(!m.stable);
        assert!((m.control_tv - 0.02 * 2999.0).abs() < 1e-9);
        let m = compute(&s, Outcome::Diverged { t_s: 2.0 }, BOUNDS, false);
        assert!(!m.stable);
    }

    #[test]
    fn step_figures_of_a_first_order_response() {
        // Step 0 -> 1 rad at t = 1 s, response 1 - exp(-(t-1)/0.1) with 10 % overshoot
        // added as a bump: check rise time (2.2 tau), overshoot and settling.
        let tau = 0.1;
        let s: Vec<_> = (0..4000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let r = if t < 1.0 { 0.0 } else { 1.0 };
                let y = if t < 1.0 {
                    0.0
                } else {
                    1.0 - (-(t - 1.0) / tau).exp()
                };
                sample(t, r, y, 0.0)
            })
            .collect();
        let m = compute(&s, Outcome::Completed, BOUNDS, true);
        assert!(
            (m.rise_time_s.unwrap() - tau * 9f64.ln()).abs() < 2e-3,
            "{m:?}"
        );
        assert_eq!(m.overshoot_pct, Some(0.0));
        assert!(
            (m.settling_time_s.unwrap() - tau * 50f64.ln()).abs() < 2e-3,
            "{m:?}"
        );
        assert!(m.steady_state_err_deg.unwrap() < 1e-6);
    }
}
