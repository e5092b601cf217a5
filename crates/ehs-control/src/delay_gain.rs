//! Joint online estimate of the dead time, the valve's flow gain and the actuator's
//! leakage from the delayed measurements: a bank of two-parameter least squares, one per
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
//! y_k  = [P_L(k) - P_L(k-w)]/kh + A1R*(theta(k) - theta(k-w)) + Cts*Ps*w*T
//! f_kd = T * sum_j Q_L(Kv*u(j-1-d), P_L(j))          (the model's valve flow)
//! p_k  = -Ctp * T * sum_j P_L(j)                     (the model's leakage flow)
//! y_k  = g * f_kd + l * p_k                          (g, l: relative to the model's)
//! ```
//!
//! No signal is differentiated; noise on the measured angle and pressure enters `y` only
//! (no bias). The least squares forget old data towards the model's values (stabilised
//! forgetting) and learn nothing while the valve's flow barely moves the joint.
//! Allocation-free after construction.

use ehs_model::Derived;

use crate::params::AdaptationParams;

/// One candidate dead time's estimator, in information form.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    /// Information matrix [[a, b], [b, c]].
    info: [f64; 3],
    /// Information vector.
    info_y: [f64; 2],
    /// Relative flow gain and leakage.
    x: [f64; 2],
    /// Filtered squared prediction error (a priori), (rad/s)^2.
    residual: f64,
}

/// The estimates for the law and the predictor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DelayGain {
    /// Dead time, whole samples.
    pub delay_samples: usize,
    /// Flow gain relative to the model's.
    pub gain: f64,
    /// Leakage relative to the model's.
    pub leakage: f64,
    /// Whether the data have excited the estimators enough to trust them.
    pub converged: bool,
    /// The dead time is an end of the search band.
    pub at_limit: bool,
}

/// A fixed ring of the last `len` values.
#[derive(Clone, Debug)]
struct Ring {
    buf: Box<[f64]>,
    head: usize,
}

impl Ring {
    fn new(len: usize) -> Self {
        Self {
            buf: vec![0.0; len.max(1)].into_boxed_slice(),
            head: 0,
        }
    }

    fn len(&self) -> usize {
        self.buf.len()
    }

    fn push(&mut self, x: f64) {
        self.head = (self.head + 1) % self.buf.len();
        self.buf[self.head] = x;
    }

    /// The value pushed `age` pushes ago (0: the newest).
    fn ago(&self, age: usize) -> f64 {
        let n = self.buf.len();
        self.buf[(self.head + n - age % n) % n]
    }

    fn fill(&mut self, x: f64) {
        self.buf.fill(x);
    }
}

/// A bank of flow-gain and leakage estimators over candidate dead times.
#[derive(Clone, Debug)]
pub struct DelayGainBank {
    m: Derived,
    period_s: f64,
    window: usize,
    /// Smallest candidate delay, samples.
    d_min: usize,
    candidates: Box<[Candidate]>,
    /// Applied currents, long enough for the largest candidate delay plus the window.
    currents: Ring,
    /// Measured angle and load pressure over the window.
    theta: Ring,
    pl: Ring,
    /// Per candidate, the window's flow terms (candidate-major rings of `window`).
    terms: Box<[f64]>,
    term_head: usize,
    samples_seen: usize,
    /// 1/(A1R*w): a flow term over the window becomes the mean speed it gives, rad/s.
    scale: f64,
    forgetting: f64,
    /// Prior information (diagonal) and values.
    prior_info: [f64; 2],
    prior_x: [f64; 2],
    residual_gain: f64,
    /// Excited time a new best candidate must stay best before it is selected, s.
    dwell_s: f64,
    min_excitation: f64,
    selected: usize,
    /// The candidate with the smallest residual, and for how long (excited time) it has
    /// been.
    leader: usize,
    leader_for_s: f64,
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
            1.0 / (params.leakage_prior_std * params.leakage_prior_std),
        ];
        let prior_x = [1.0, 1.0];
        let init = Candidate {
            info: [prior_info[0], 0.0, prior_info[1]],
            info_y: [prior_info[0] * prior_x[0], prior_info[1] * prior_x[1]],
            x: prior_x,
            residual: 0.0,
        };
        Self {
            m,
            period_s,
            window,
            d_min,
            candidates: vec![init; count].into_boxed_slice(),
            currents: Ring::new(d_max + window + 2),
            theta: Ring::new(window + 1),
            pl: Ring::new(window + 1),
            terms: vec![0.0; count * window].into_boxed_slice(),
            term_head: 0,
            samples_seen: 0,
            scale: 1.0 / (m.a1r * window as f64),
            forgetting: params.forgetting,
            prior_info,
            prior_x,
            residual_gain: 1.0 - (-period_s / params.residual_time_constant_s).exp(),
            dwell_s: params.dead_time_dwell_s,
            min_excitation: params.min_excitation,
            selected: nominal_delay - d_min,
            leader: nominal_delay - d_min,
            leader_for_s: 0.0,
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
        self.terms.fill(0.0);
        self.samples_seen = 0;
    }

    /// The current estimates.
    pub fn estimate(&self) -> DelayGain {
        let c = &self.candidates[self.selected];
        DelayGain {
            delay_samples: self.d_min + self.selected,
            gain: c.x[0],
            leakage: c.x[1],
            converged: self.informative >= self.converge_after,
            at_limit: self.selected == 0 || self.selected + 1 == self.candidates.len(),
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
        let per_amp_pos = self.scale * m.load_flow_m3_s(m.kv, pl_mid);
        let per_amp_neg = -self.scale * m.load_flow_m3_s(-m.kv, pl_mid);
        let slot = self.term_head;
        self.term_head = (self.term_head + 1) % w;
        for (i, terms) in self.terms.chunks_exact_mut(w).enumerate() {
            // u(j-1-d) for j = newest: the newest push is u(k-1), so `d` pushes ago.
            let u = self.currents.ago(self.d_min + i);
            terms[slot] = u * if u >= 0.0 { per_amp_pos } else { per_amp_neg };
        }
        if self.samples_seen <= self.currents.len() {
            return;
        }
        let sum_pl: f64 = (0..w)
            .map(|age| 0.5 * (self.pl.ago(age) + self.pl.ago(age + 1)))
            .sum();
        let y = self.scale / t
            * ((self.pl.ago(0) - self.pl.ago(w)) / m.kh
                + m.a1r * (self.theta.ago(0) - self.theta.ago(w))
                + m.cts * m.ps * t * w as f64);
        let p = -self.scale * m.ctp * sum_pl;
        if self.learn(y, p) {
            self.informative += t;
            self.select(t);
        }
    }

    /// One least-squares step of every candidate; false if the data taught nothing.
    fn learn(&mut self, y: f64, p: f64) -> bool {
        let lambda = self.forgetting;
        let (pi, px) = (self.prior_info, self.prior_x);
        let w = self.window;
        let mut excited = false;
        for (c, terms) in self.candidates.iter_mut().zip(self.terms.chunks_exact(w)) {
            let f: f64 = terms.iter().sum();
            let e = y - c.x[0] * f - c.x[1] * p;
            c.residual += self.residual_gain * (e * e - c.residual);
            if f.abs() < self.min_excitation {
                continue;
            }
            excited = true;
            let [a, b, d] = c.info;
            let a = lambda * a + (1.0 - lambda) * pi[0] + f * f;
            let b = lambda * b + f * p;
            let d = lambda * d + (1.0 - lambda) * pi[1] + p * p;
            let ya = lambda * c.info_y[0] + (1.0 - lambda) * pi[0] * px[0] + f * y;
            let yb = lambda * c.info_y[1] + (1.0 - lambda) * pi[1] * px[1] + p * y;
            let det = a * d - b * b;
            if det > 0.0 {
                c.x = [(d * ya - b * yb) / det, (a * yb - b * ya) / det];
            }
            c.info = [a, b, d];
            c.info_y = [ya, yb];
        }
        excited
    }

    /// Switches to the candidate with the smallest residual once it has stayed the
    /// smallest for the dwell time (noise makes neighbouring residuals cross often; a
    /// real change of the dead time keeps one ahead).
    fn select(&mut self, dt_s: f64) {
        let best = self
            .candidates
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.residual.total_cmp(&b.1.residual))
            .map_or(self.selected, |(i, _)| i);
        if best == self.leader {
            self.leader_for_s += dt_s;
        } else {
            self.leader = best;
            self.leader_for_s = 0.0;
        }
        if self.leader_for_s >= self.dwell_s {
            self.selected = self.leader;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_model::{FractionalDeadTime, Plant, PlantParams, PlantState};

    /// Drives a plant open loop with a 1 Hz current (a weak angle feedback keeps it in
    /// range), feeds the bank the delayed, noisy measurement; returns the bank.
    fn identify(
        plant: &PlantParams,
        model: &PlantParams,
        noise_rad: f64,
        seconds: f64,
    ) -> DelayGainBank {
        identify_with(plant, model, noise_rad, seconds, 1.0, 0.0)
    }

    /// As [`identify`], the valve's flow acting with `sign` on the commanded current, a
    /// second tone of relative size `excite` added to the current.
    fn identify_with(
        plant: &PlantParams,
        model: &PlantParams,
        noise_rad: f64,
        seconds: f64,
        sign: f64,
        excite: f64,
    ) -> DelayGainBank {
        let period = 1e-3;
        let mut p = Plant::new(plant);
        let start = PlantState {
            pl_pa: plant.gravity_torque * 0.0f64.sin() / plant.derived().a1r,
            ..PlantState::default()
        };
        p.set_state(start);
        let mut delay = FractionalDeadTime::new(plant.dead_time_s, period, start);
        let nominal = ehs_model::samples_for(model.dead_time_s, period);
        let mut bank = DelayGainBank::new(
            model.derived(),
            nominal,
            period,
            &AdaptationParams::default(),
        );
        bank.restart(0.0, start.pl_pa);
        let mut rng = 0x2545_F491_4F6C_DD1Du64;
        let mut gauss = move || {
            // Box-Muller on a xorshift: deterministic test noise.
            let mut uni = || {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                (rng >> 11) as f64 / (1u64 << 53) as f64
            };
            let (a, b) = (uni().max(1e-300), uni());
            (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        };
        let mut u = 0.0;
        let steps = (seconds / period) as usize;
        for k in 0..steps {
            let seen = delay.push(p.state());
            bank.update(seen.theta_rad + noise_rad * gauss(), seen.pl_pa, u);
            let t = k as f64 * period;
            let w = 2.0 * std::f64::consts::PI * t;
            // Without the second tone, 1 Hz; with it, a slow wide swing (gravity) and a
            // quick small one (inertia).
            let slow = if excite > 0.0 { 0.25 } else { 1.0 };
            u = 0.003 * (slow * w).cos() + excite * 0.002 * (3.0 * w).sin()
                - 0.02 * p.state().theta_rad;
            p.advance(sign * u, 0.0, period);
        }
        bank
    }

    fn at_delay(dead_time_s: f64) -> PlantParams {
        PlantParams {
            dead_time_s,
            ..PlantParams::default()
        }
    }

    #[test]
    fn finds_the_dead_time_and_the_gain_of_an_exact_model_with_and_without_noise() {
        for noise in [0.0, 1e-3] {
            let e = identify(&at_delay(0.1), &at_delay(0.1), noise, 8.0).estimate();
            assert_eq!(e.delay_samples, 100, "noise {noise}: {e:?}");
            assert!((e.gain - 1.0).abs() < 0.01, "noise {noise}: {e:?}");
            assert!(e.converged && !e.at_limit);
        }
    }

    #[test]
    fn finds_a_wrong_dead_time_and_flow_gain_together() {
        let plant = PlantParams {
            Kv: 0.8 * PlantParams::default().Kv,
            ..at_delay(0.107)
        };
        let e = identify(&plant, &at_delay(0.1), 0.0, 8.0).estimate();
        assert_eq!(e.delay_samples, 107, "{e:?}");
        assert!((e.gain - 0.8).abs() < 0.01, "{e:?}");
        // Beyond the search band the estimate sits at its end and says so.
        let e = identify(&at_delay(0.13), &at_delay(0.1), 0.0, 8.0).estimate();
        assert_eq!(e.delay_samples, 112, "{e:?}");
        assert!(e.at_limit);
    }

    #[test]
    fn a_larger_leakage_barely_moves_the_dead_time_and_the_gain() {
        // Leakage flow is proportional to P_L, which (with little gravity in the swing)
        // follows the acceleration, as a dead-time error's flow does: online the two are
        // told apart only by a rich motion, so the leakage estimate leans on its prior
        // (docs/robust-control.md). What matters here is that the other estimates hold.
        let plant = PlantParams {
            Ci: 4.0 * PlantParams::default().Ci,
            ..at_delay(0.1)
        };
        let e = identify_with(&plant, &at_delay(0.1), 0.0, 10.0, 1.0, 1.0).estimate();
        assert!(e.delay_samples.abs_diff(100) <= 2, "{e:?}");
        assert!((e.gain - 1.0).abs() < 0.03, "{e:?}");
        assert!(e.leakage > 1.2, "moves towards the larger leakage: {e:?}");
    }

    #[test]
    fn learns_nothing_while_the_valve_is_closed() {
        let params = AdaptationParams::default();
        let m = PlantParams::default().derived();
        let mut bank = DelayGainBank::new(m, 100, 1e-3, &params);
        bank.restart(0.1, 1.0e6);
        let before = bank.estimate();
        for k in 0..5000 {
            // A joint at rest whose pressure drifts: nothing the valve did.
            bank.update(0.1, 1.0e6 + f64::from(k), 0.0);
        }
        let after = bank.estimate();
        assert_eq!(before.gain, after.gain);
        assert_eq!(before.delay_samples, after.delay_samples);
        assert!(!after.converged);
    }

    #[test]
    fn a_reversed_valve_gives_a_negative_gain() {
        let e = identify_with(&at_delay(0.1), &at_delay(0.1), 0.0, 4.0, -1.0, 0.0).estimate();
        assert!(e.gain < 0.0, "{e:?}");
    }
}
