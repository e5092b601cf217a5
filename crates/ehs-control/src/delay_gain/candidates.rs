//! The bank's candidates, one per dead time, field by field (structure of arrays) and
//! without branches in the per-period loops, so that the compiler can run several
//! candidates at once: the bank is most of the robust SMC-SP's cost per period.

/// The valve's flow and its supply sensitivity per current at one period's load
/// pressure, for positive and negative currents (scaled: rad/s per A).
#[derive(Clone, Copy, Debug, Default)]
pub struct PerAmp {
    /// Flow and supply terms per A of positive current.
    pub pos: [f64; 2],
    /// The same for negative current.
    pub neg: [f64; 2],
}

impl PerAmp {
    /// The flow and supply terms of current `u`, A.
    pub fn terms(&self, u: f64) -> [f64; 2] {
        let (up, un) = (u.max(0.0), u.min(0.0));
        [
            up * self.pos[0] + un * self.neg[0],
            up * self.pos[1] + un * self.neg[1],
        ]
    }
}

/// Per period: the forgetting factor and what the prior adds to the information matrix
/// (diagonal) and vector (stabilised forgetting).
#[derive(Clone, Copy, Debug)]
pub struct Step {
    /// Forgetting factor.
    pub lambda: f64,
    /// Prior information added to the gain's and the supply's diagonal.
    pub prior: [f64; 2],
    /// Prior information times the prior values.
    pub prior_y: [f64; 2],
    /// Gain of the residuals' filter.
    pub residual_gain: f64,
    /// Least |flow term| that teaches, rad/s.
    pub min_excitation: f64,
}

/// Every candidate's estimator, in information form.
#[derive(Clone, Debug)]
pub struct Candidates {
    /// The window's flow and supply terms (running sums), rad/s.
    pub flow: Box<[f64]>,
    pub supply: Box<[f64]>,
    /// Information matrix [[a, b], [b, d]] and vector [ya, yb].
    a: Box<[f64]>,
    b: Box<[f64]>,
    d: Box<[f64]>,
    ya: Box<[f64]>,
    yb: Box<[f64]>,
    /// Relative flow gain g, and g times the relative supply change h.
    pub g: Box<[f64]>,
    pub h: Box<[f64]>,
    /// Filtered squared prediction error (a priori), (rad/s)^2.
    pub residual: Box<[f64]>,
}

impl Candidates {
    /// `count` candidates at the prior `prior_info` (diagonal) and `prior_x`.
    pub fn new(count: usize, prior_info: [f64; 2], prior_x: [f64; 2]) -> Self {
        let col = |v: f64| vec![v; count].into_boxed_slice();
        Self {
            flow: col(0.0),
            supply: col(0.0),
            a: col(prior_info[0]),
            b: col(0.0),
            d: col(prior_info[1]),
            ya: col(prior_info[0] * prior_x[0]),
            yb: col(prior_info[1] * prior_x[1]),
            g: col(prior_x[0]),
            h: col(prior_x[1]),
            residual: col(0.0),
        }
    }

    /// How many.
    pub fn len(&self) -> usize {
        self.g.len()
    }

    /// Slides every window by one period: the currents entering (`entering_u`, oldest
    /// first, i.e. the largest delay first) at `entering`'s pressure, those leaving
    /// (`leaving_u`, the same order) at `leaving`'s.
    pub fn slide(
        &mut self,
        entering_u: &[f64],
        leaving_u: &[f64],
        entering: PerAmp,
        leaving: PerAmp,
    ) {
        let candidates = self.flow.iter_mut().zip(self.supply.iter_mut());
        let currents = entering_u.iter().rev().zip(leaving_u.iter().rev());
        for ((flow, supply), (&u_new, &u_old)) in candidates.zip(currents) {
            let (new, old) = (entering.terms(u_new), leaving.terms(u_old));
            *flow += new[0] - old[0];
            *supply += new[1] - old[1];
        }
    }

    /// The model's flow for candidate `i`, rad/s.
    pub fn fit(&self, i: usize) -> f64 {
        self.g[i] * self.flow[i] + self.h[i] * self.supply[i]
    }

    /// One least-squares step of every candidate on the equation's left side `y`
    /// (rad/s); returns how many were excited enough to learn.
    pub fn learn(&mut self, y: f64, s: &Step) -> usize {
        let n = self.len();
        // Slices of one length: the loop runs without bounds checks.
        let (flow, supply) = (&self.flow[..n], &self.supply[..n]);
        let (a, b, d) = (&mut self.a[..n], &mut self.b[..n], &mut self.d[..n]);
        let (ya, yb) = (&mut self.ya[..n], &mut self.yb[..n]);
        let (g, h, residual) = (&mut self.g[..n], &mut self.h[..n], &mut self.residual[..n]);
        let mut excited = 0;
        let k = s.lambda - 1.0;
        for i in 0..n {
            let (f, p) = (flow[i], supply[i]);
            let e = y - g[i] * f - h[i] * p;
            residual[i] += s.residual_gain * (e * e - residual[i]);
            // Learn (and forget) only while the valve's flow moves the joint.
            let teaches = f.abs() >= s.min_excitation;
            excited += usize::from(teaches);
            let w = f64::from(u8::from(teaches));
            a[i] += w * (k * a[i] + s.prior[0] + f * f);
            b[i] += w * (k * b[i] + f * p);
            d[i] += w * (k * d[i] + s.prior[1] + p * p);
            ya[i] += w * (k * ya[i] + s.prior_y[0] + f * y);
            yb[i] += w * (k * yb[i] + s.prior_y[1] + p * y);
            // Positive definite by the prior: the determinant never vanishes.
            let inv = (a[i] * d[i] - b[i] * b[i]).recip();
            g[i] = (d[i] * ya[i] - b[i] * yb[i]) * inv;
            h[i] = (a[i] * yb[i] - b[i] * ya[i]) * inv;
        }
        excited
    }

    /// Re-expresses every estimate about a supply `ratio` times the present one.
    pub fn relinearise(&mut self, ratio: f64) {
        for i in 0..self.g.len() {
            // h/g = ratio_i - 1 about the old supply is ratio_i / ratio - 1 about the new.
            let g = self.g[i];
            let h = g * ((1.0 + self.h[i] / g) / ratio - 1.0);
            self.h[i] = h;
            self.ya[i] = self.a[i] * g + self.b[i] * h;
            self.yb[i] = self.b[i] * g + self.d[i] * h;
        }
    }

    /// The candidate with the smallest residual.
    pub fn best(&self) -> usize {
        self.residual
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i)
    }
}
