//! Joint online estimate of the dead time, the valve's flow gain and the supply pressure
//! from the delayed measurements: a bank of two-parameter least squares, one per
//! candidate dead time, on the load-pressure equation written over a short window; the
//! candidate whose estimator explains the data best gives all three.
//!
//! Either estimate alone fails where the other is wrong (a gain estimated with the wrong
//! delay is biased; a delay chosen with the wrong gain is wrong), so they are estimated
//! together (`docs/robust-control.md`).
//!
//! For measurement k (the state of the plant n samples earlier) and candidate delay d,
//! over the last `w` samples, divided by kh*T*A1R*w so that every term reads as the
//! window's mean speed (rad/s) it stands for:
//!
//! ```text
//! y_k  = [P_L(k) - P_L(k-w)]/kh + A1R*(theta(k) - theta(k-w)) + Ctp*T*sum_j P_L(j) + Cts*Ps*w*T
//! f_kd = T * sum_j Q_L(Kv*u(j-1-d), P_L(j))          (the model's valve flow)
//! s_kd = T * sum_j Ps * dQ_L/dPs                     (its change with the supply)
//! y_k  = g * f_kd + h * s_kd                         (g: flow gain, h/g: supply, relative)
//! ```
//!
//! The supply term (the flow times Ps/(2(Ps -+ P_L))) is a product of current and
//! pressure, unlike a dead-time error's flow (the flow's rate): the two stay apart even
//! on a single sine. Leakage, whose flow follows P_L like a dead-time error's does on a
//! sine, is left at the model's value online (`ehs-sim identify` finds it from a rich
//! excitation).
//!
//! No signal is differentiated; noise on the measured angle and pressure enters `y` only
//! (no bias). The least squares forget old data towards the model's values (stabilised
//! forgetting) and learn nothing while the valve's flow barely moves the joint.
//! Allocation-free after construction.

use ehs_model::Derived;

mod candidates;
mod hydraulics;

use crate::params::AdaptationParams;
use crate::ring::Ring;
use candidates::{Candidates, PerAmp, Step};
use hydraulics::Hydraulics;

/// The estimates for the law and the predictor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DelayGain {
    /// Dead time, whole samples.
    pub delay_samples: usize,
    /// Flow gain relative to the model's.
    pub gain: f64,
    /// Supply pressure relative to the model's.
    pub supply: f64,
    /// Leakage relative to the model's.
    pub leakage: f64,
    /// Hydraulic stiffness kh (bulk modulus over volume) relative to the model's.
    pub stiffness: f64,
    /// Whether the data have excited the estimators enough to trust them.
    pub converged: bool,
    /// The dead time is an end of the search band.
    pub at_limit: bool,
    /// The dead time between samples (the residuals' vertex), samples.
    pub delay_fractional_samples: f64,
}

/// How far past half a sample the vertex must sit before the dead time moves, samples.
const SWITCH_MARGIN_SAMPLES: f64 = 0.1;

/// Excited time the dead time must have been settled before leakage and compliance
/// are learnt, s (while it moves, its error would be taken for them).
const SETTLED_S: f64 = 0.5;

/// Periods between moves of the supply the flow terms are computed at.
const RELINEARISE_EVERY: usize = 100;
/// Relative supply changes smaller than this are not worth a move.
const RELINEARISE_BELOW: f64 = 0.002;

/// Periods between exact recomputations of the running sums.
const RESUM_EVERY: usize = 1024;

/// A bank of flow-gain and supply estimators over candidate dead times.
#[derive(Clone, Debug)]
pub struct DelayGainBank {
    /// The model, its supply pressure moved to the estimate.
    m: Derived,
    /// The model's supply pressure as configured, Pa.
    nominal_ps: f64,
    /// Leakage and compliance fitted on the selected candidate's residual.
    hydraulics: Hydraulics,
    period_s: f64,
    window: usize,
    /// Smallest candidate delay, samples.
    d_min: usize,
    candidates: Candidates,
    /// Applied currents, long enough for the largest candidate delay plus the window.
    currents: Ring<f64>,
    /// Measured angle and load pressure over the window.
    theta: Ring<f64>,
    pl: Ring<f64>,
    /// The valve's flow per current at each period's mean load pressure, for positive
    /// and negative currents (scaled: rad/s per A), over the window.
    per_amp: Ring<PerAmp>,
    /// Running sum of the window's mean load pressures, Pa.
    sum_pl: f64,
    samples_seen: usize,
    /// Samples after a restart before every window holds data.
    filled_after: usize,
    /// 1/(A1R*w): a flow term over the window becomes the mean speed it gives, rad/s.
    scale: f64,
    /// What every learning step needs.
    step: Step,
    /// Excited time a new best candidate must stay best before it is selected, s.
    dwell_s: f64,
    selected: usize,
    /// The candidate of the nominal dead time.
    nominal: usize,
    /// The candidate with the smallest residual, and for how long (excited time) it has
    /// been.
    leader: usize,
    leader_for_s: f64,
    /// The residuals' vertex: the dead time between samples, samples.
    vertex_samples: f64,
    /// How long (excited time) the vertex has stayed within half a sample of the
    /// selected dead time, s.
    settled_for_s: f64,
    informative: f64,
    converge_after: f64,
}

impl DelayGainBank {
    /// A bank for the model `m` and the nominal dead time of `nominal_delay` samples at
    /// period `period_s`; candidates span `params.dead_time_search_s` either side.
    pub fn new(m: Derived, nominal_delay: usize, period_s: f64, params: &AdaptationParams) -> Self {
        let span = (params.dead_time_search_s / period_s).round() as usize;
        let d_min = nominal_delay.saturating_sub(span);
        let d_max = nominal_delay + span;
        let count = d_max - d_min + 1;
        let window = params.window_samples.max(1);
        let prior_info = [
            1.0 / (params.flow_gain_prior_std * params.flow_gain_prior_std),
            1.0 / (params.supply_prior_std * params.supply_prior_std),
        ];
        let prior_x = [1.0, 0.0];
        let share = 1.0 - params.forgetting;
        let prior = [share * prior_info[0], share * prior_info[1]];
        Self {
            m,
            nominal_ps: m.ps,
            hydraulics: Hydraulics::new(params),
            period_s,
            window,
            d_min,
            candidates: Candidates::new(count, prior_info, prior_x),
            currents: Ring::new(d_max + window + 2, 0.0),
            theta: Ring::new(window, 0.0),
            pl: Ring::new(window + 1, 0.0),
            per_amp: Ring::new(window, PerAmp::default()),
            sum_pl: 0.0,
            samples_seen: 0,
            filled_after: d_max + window + 2,
            scale: 1.0 / (m.a1r * window as f64),
            step: Step {
                lambda: params.forgetting,
                prior,
                prior_y: [prior[0] * prior_x[0], prior[1] * prior_x[1]],
                residual_gain: 1.0 - (-period_s / params.residual_time_constant_s).exp(),
                min_excitation: params.min_excitation,
            },
            dwell_s: params.dead_time_dwell_s,
            selected: nominal_delay - d_min,
            nominal: nominal_delay - d_min,
            leader: nominal_delay - d_min,
            leader_for_s: 0.0,
            vertex_samples: nominal_delay as f64,
            settled_for_s: 0.0,
            informative: 0.0,
            converge_after: params.converge_after_s,
        }
    }

    /// Forgets the windows but not the estimates (a new start: the windows refill
    /// before the estimators learn again).
    pub fn restart(&mut self, theta_rad: f64, pl_pa: f64) {
        self.currents.fill(0.0);
        self.theta.fill(theta_rad);
        self.pl.fill(pl_pa);
        self.per_amp.fill(PerAmp::default());
        self.resum();
        self.samples_seen = 0;
    }

    /// Back to the prior (the model as configured, the nominal dead time), as if new;
    /// in place. The windows are emptied too: [`Self::restart`] refills them.
    pub fn forget(&mut self) {
        self.m.ps = self.nominal_ps;
        self.hydraulics.forget();
        self.candidates.forget();
        (self.selected, self.leader) = (self.nominal, self.nominal);
        self.leader_for_s = 0.0;
        self.vertex_samples = (self.d_min + self.nominal) as f64;
        self.settled_for_s = 0.0;
        self.informative = 0.0;
    }

    /// The current estimates.
    pub fn estimate(&self) -> DelayGain {
        let (i, c) = (self.selected, &self.candidates);
        DelayGain {
            delay_samples: self.d_min + self.selected,
            gain: c.gain(i),
            supply: self.m.ps / self.nominal_ps * (1.0 + c.supply_change(i)),
            // Weakly determined online: kept within a plausible range.
            leakage: self.hydraulics.leakage().clamp(0.1, 10.0),
            stiffness: (1.0 / self.hydraulics.compliance().max(0.1)).clamp(0.3, 3.0),
            converged: self.informative >= self.converge_after,
            at_limit: self.selected == 0 || self.selected + 1 == self.candidates.len(),
            delay_fractional_samples: self.vertex_samples,
        }
    }

    /// The smallest and largest candidate delays, samples.
    pub fn delay_range(&self) -> (usize, usize) {
        (self.d_min, self.d_min + self.candidates.len() - 1)
    }

    /// Feeds one period: the measurement that arrived (delayed angle rad, load pressure
    /// Pa) and the current applied over the previous period, A.
    pub fn update(&mut self, theta_rad: f64, pl_pa: f64, applied_a: f64) {
        self.currents.push(applied_a);
        self.theta.push(theta_rad);
        self.pl.push(pl_pa);
        self.samples_seen += 1;
        let m = &self.m;
        let (t, w) = (self.period_s, self.window);
        // The orifice at the mean load pressure over the last period.
        let pl_mid = 0.5 * (self.pl.ago(0) + self.pl.ago(1));
        let per_amp = |sign: f64| {
            let q = sign * self.scale * m.load_flow_m3_s(sign * m.kv, pl_mid);
            let dp = (m.ps - sign * pl_mid).max(m.laminar_band);
            [q, q * m.ps / (2.0 * dp)]
        };
        let entering = PerAmp {
            pos: per_amp(1.0),
            neg: per_amp(-1.0),
        };
        let leaving = self.per_amp.ago(w - 1);
        let pl_leaving = 0.5 * (self.pl.ago(w) + self.pl.ago(w + 1));
        self.per_amp.push(entering);
        self.sum_pl += pl_mid - pl_leaving;
        // u(j-1-d) for the newest j: the newest push is u(k-1), so `d` pushes ago; the
        // term leaving the window is w periods older.
        let n = self.candidates.len();
        self.candidates.slide(
            self.currents.recent(self.d_min, n),
            self.currents.recent(self.d_min + w, n),
            entering,
            leaving,
        );
        if self.samples_seen.is_multiple_of(RESUM_EVERY) {
            self.resum();
        }
        if self.samples_seen <= self.filled_after {
            return;
        }
        let m = &self.m;
        let q = self.scale / t * (self.pl.ago(0) - self.pl.ago(w)) / m.kh;
        let p = self.scale * m.ctp * self.sum_pl;
        let y = q
            + p
            + self.scale / t
                * (m.a1r * (self.theta.ago(0) - self.theta.ago(w)) + m.cts * m.ps * t * w as f64)
            + self.hydraulics.correction(q, p);
        if self.candidates.learn(y, &self.step) > 0 {
            let (i, c) = (self.selected, &self.candidates);
            if self.settled_for_s >= SETTLED_S && i > 0 && i + 1 < c.len() {
                let per_sample = 0.5 * (c.fit(i + 1) - c.fit(i - 1));
                self.hydraulics.learn(c.fit(i) - y, q, p, per_sample);
            }
            self.informative += t;
            self.select(t);
            if self.samples_seen.is_multiple_of(RELINEARISE_EVERY) {
                self.relinearise();
            }
        }
    }

    /// Moves the supply pressure the flow terms are computed at to the estimate (a
    /// Gauss-Newton step: the supply term is the flow's first-order change, accurate
    /// only near the pressure it is taken at), and re-expresses every candidate's
    /// estimate about it.
    fn relinearise(&mut self) {
        let (i, c) = (self.selected, &self.candidates);
        let ratio = 1.0 + c.supply_change(i);
        if !ratio.is_finite() || (ratio - 1.0).abs() < RELINEARISE_BELOW {
            return;
        }
        let ratio = ratio.clamp(0.9, 1.1);
        self.m.ps *= ratio;
        self.candidates.relinearise(ratio);
    }

    /// Recomputes the running sums exactly (they drift by rounding).
    fn resum(&mut self) {
        let w = self.window;
        self.sum_pl = (0..w)
            .map(|age| 0.5 * (self.pl.ago(age) + self.pl.ago(age + 1)))
            .sum();
        for i in 0..self.candidates.len() {
            let d = self.d_min + i;
            let [f, s] = (0..w).fold([0.0; 2], |acc, age| {
                let t = self.per_amp.ago(age).terms(self.currents.ago(d + age));
                [acc[0] + t[0], acc[1] + t[1]]
            });
            self.candidates.set_window(i, [f, s]);
        }
    }

    /// The dead time (fractional, in samples) at the vertex of the parabola through the
    /// smallest residual and its two neighbours: near the true dead time the residual
    /// grows with the square of the delay error.
    fn vertex(&self) -> f64 {
        let best = self.candidates.best();
        let r = |i: usize| self.candidates.residual(i);
        let offset = if best == 0 || best + 1 == self.candidates.len() {
            0.0
        } else {
            let (lo, mid, hi) = (r(best - 1), r(best), r(best + 1));
            let curvature = lo - 2.0 * mid + hi;
            if curvature > 0.0 {
                (0.5 * (lo - hi) / curvature).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        };
        (self.d_min + best) as f64 + offset
    }

    /// Moves to the whole dead time nearest the residuals' vertex once that has stayed
    /// more than half a sample (plus a margin) from the present one for the dwell time.
    fn select(&mut self, dt_s: f64) {
        self.vertex_samples = self.vertex();
        let target = (self.vertex_samples.round() as usize)
            .clamp(self.d_min, self.d_min + self.candidates.len() - 1)
            - self.d_min;
        let away = (self.vertex_samples - (self.d_min + self.selected) as f64).abs();
        self.settled_for_s = if away < 0.5 {
            self.settled_for_s + dt_s
        } else {
            0.0
        };
        if target != self.selected && away > 0.5 + SWITCH_MARGIN_SAMPLES && target == self.leader {
            self.leader_for_s += dt_s;
        } else {
            self.leader = target;
            self.leader_for_s = 0.0;
        }
        if self.leader_for_s >= self.dwell_s {
            self.selected = self.leader;
            self.leader_for_s = 0.0;
        }
    }
}

#[cfg(test)]
mod tests;
