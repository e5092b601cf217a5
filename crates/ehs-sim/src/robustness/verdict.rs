//! Whether a case met its target, and the figures that say so.

use super::scenario::{Outcome, Scenario};

/// One case's figures and verdict.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// RMS error of the robust SMC-SP, deg.
    pub rmse_deg: f64,
    /// Its peak error, deg.
    pub peak_deg: f64,
    /// Its current's total variation relative to the reference case's (if any).
    pub tv_ratio: Option<f64>,
    /// PID-SP's RMS error, deg.
    pub pid_rmse_deg: f64,
    /// What fell short, empty if nothing did.
    pub short: Vec<String>,
}

impl Verdict {
    /// Judges `outcome` of `scenario`; `tv_reference` is the reference case's current
    /// total variation, A.
    pub fn judge(scenario: &Scenario, outcome: &Outcome, tv_reference: Option<f64>) -> Self {
        let m = &outcome.robust.metrics;
        let t = &scenario.target;
        let rmse = m.rmse_deg.unwrap_or(f64::INFINITY);
        let peak = m.max_abs_err_deg.unwrap_or(f64::INFINITY);
        let pid = outcome.pid.metrics.rmse_deg.unwrap_or(f64::INFINITY);
        let tv_ratio = tv_reference.map(|r| m.control_tv / r);
        let mut short = Vec::new();
        if !m.stable {
            short.push("not stable".to_owned());
        }
        if let Some(max) = t.rmse_max_deg.filter(|&max| rmse > max) {
            short.push(format!("RMS {rmse:.4} > {max} deg"));
        }
        if let Some(max) = t.peak_max_deg.filter(|&max| peak > max) {
            short.push(format!("peak {peak:.3} > {max} deg"));
        }
        if let (Some(max), Some(r)) = (t.tv_ratio_max, tv_ratio)
            && r > max
        {
            short.push(format!("current TV {r:.1}x > {max}x"));
        }
        if t.beats_pid && rmse >= pid {
            short.push(format!("not better than PID-SP ({pid:.4} deg)"));
        }
        Self {
            rmse_deg: rmse,
            peak_deg: peak,
            tv_ratio,
            pid_rmse_deg: pid,
            short,
        }
    }

    /// True when the target was met.
    pub fn met(&self) -> bool {
        self.short.is_empty()
    }
}
