//! The bank's candidates, one per dead time, in blocks of [`LANES`] stored field by field
//! and without branches in the per-period loops, so that the compiler runs a block's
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

/// Candidates per block: one field of a block is one or two SIMD registers.
const LANES: usize = 4;

/// One field of a block's candidates.
type Lane = [f64; LANES];

/// [`LANES`] candidates' estimators, in information form.
#[derive(Clone, Copy, Debug)]
struct Block {
    /// The window's flow and supply terms (running sums), rad/s.
    flow: Lane,
    supply: Lane,
    /// Information matrix [[a, b], [b, d]] and vector [ya, yb].
    a: Lane,
    b: Lane,
    d: Lane,
    ya: Lane,
    yb: Lane,
    /// Relative flow gain g, and g times the relative supply change h.
    g: Lane,
    h: Lane,
    /// Filtered squared prediction error (a priori), (rad/s)^2.
    residual: Lane,
}

impl Block {
    /// A block at the prior `prior_info` (diagonal) and `prior_x`.
    fn new(prior_info: [f64; 2], prior_x: [f64; 2]) -> Self {
        Self {
            flow: [0.0; LANES],
            supply: [0.0; LANES],
            a: [prior_info[0]; LANES],
            b: [0.0; LANES],
            d: [prior_info[1]; LANES],
            ya: [prior_info[0] * prior_x[0]; LANES],
            yb: [prior_info[1] * prior_x[1]; LANES],
            g: [prior_x[0]; LANES],
            h: [prior_x[1]; LANES],
            residual: [0.0; LANES],
        }
    }

    /// Slides the block's windows: currents `new_u` enter at `entering`'s pressure,
    /// `old_u` leave at `leaving`'s.
    fn slide(&mut self, new_u: &Lane, old_u: &Lane, entering: &PerAmp, leaving: &PerAmp) {
        for l in 0..LANES {
            let (new, old) = (entering.terms(new_u[l]), leaving.terms(old_u[l]));
            self.flow[l] += new[0] - old[0];
            self.supply[l] += new[1] - old[1];
        }
    }

    /// One least-squares step of the block's candidates on `y`; returns how many learnt.
    fn learn(&mut self, y: f64, s: &Step) -> usize {
        let mut excited = 0;
        let k = s.lambda - 1.0;
        for l in 0..LANES {
            let (f, p) = (self.flow[l], self.supply[l]);
            let e = y - self.g[l] * f - self.h[l] * p;
            self.residual[l] += s.residual_gain * (e * e - self.residual[l]);
            // Learn (and forget) only while the valve's flow moves the joint.
            let teaches = f.abs() >= s.min_excitation;
            excited += usize::from(teaches);
            let w = f64::from(u8::from(teaches));
            let a = self.a[l] + w * (k * self.a[l] + s.prior[0] + f * f);
            let b = self.b[l] + w * (k * self.b[l] + f * p);
            let d = self.d[l] + w * (k * self.d[l] + s.prior[1] + p * p);
            let ya = self.ya[l] + w * (k * self.ya[l] + s.prior_y[0] + f * y);
            let yb = self.yb[l] + w * (k * self.yb[l] + s.prior_y[1] + p * y);
            // Positive definite by the prior: the determinant never vanishes.
            let inv = (a * d - b * b).recip();
            self.g[l] = (d * ya - b * yb) * inv;
            self.h[l] = (a * yb - b * ya) * inv;
            (self.a[l], self.b[l], self.d[l], self.ya[l], self.yb[l]) = (a, b, d, ya, yb);
        }
        excited
    }
}

/// Every candidate's estimator, the largest dead time first (the order of the currents
/// they learn from); the last block's spare lanes see no flow (so never learn) and are
/// never selected.
#[derive(Clone, Debug)]
pub struct Candidates {
    blocks: Box<[Block]>,
    count: usize,
    /// A block at the prior (what [`Candidates::forget`] returns to).
    initial: Block,
}

impl Candidates {
    /// `count` candidates at the prior `prior_info` (diagonal) and `prior_x`.
    pub fn new(count: usize, prior_info: [f64; 2], prior_x: [f64; 2]) -> Self {
        let initial = Block::new(prior_info, prior_x);
        let blocks = vec![initial; count.div_ceil(LANES)];
        Self {
            blocks: blocks.into_boxed_slice(),
            count,
            initial,
        }
    }

    /// Back to the prior: every estimate, residual and window sum (in place).
    pub fn forget(&mut self) {
        self.blocks.fill(self.initial);
    }

    /// How many.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Candidate `i`'s (in the order of the dead times) block and lane.
    fn at(&self, i: usize) -> (&Block, usize) {
        let at = self.count - 1 - i;
        (&self.blocks[at / LANES], at % LANES)
    }

    /// Candidate `i`'s relative flow gain.
    pub fn gain(&self, i: usize) -> f64 {
        let (b, l) = self.at(i);
        b.g[l]
    }

    /// Candidate `i`'s supply term, relative (h / g: the supply's relative change).
    pub fn supply_change(&self, i: usize) -> f64 {
        let (b, l) = self.at(i);
        b.h[l] / b.g[l]
    }

    /// Candidate `i`'s filtered squared prediction error, (rad/s)^2.
    pub fn residual(&self, i: usize) -> f64 {
        let (b, l) = self.at(i);
        b.residual[l]
    }

    /// Sets candidate `i`'s window sums (flow and supply terms, rad/s), recomputed.
    pub fn set_window(&mut self, i: usize, terms: [f64; 2]) {
        let at = self.count - 1 - i;
        let b = &mut self.blocks[at / LANES];
        (b.flow[at % LANES], b.supply[at % LANES]) = (terms[0], terms[1]);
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
        let (new_u, old_u) = (entering_u.chunks(LANES), leaving_u.chunks(LANES));
        for (b, (new_u, old_u)) in self.blocks.iter_mut().zip(new_u.zip(old_u)) {
            if let (Ok(new_u), Ok(old_u)) = (<&Lane>::try_from(new_u), <&Lane>::try_from(old_u)) {
                b.slide(new_u, old_u, &entering, &leaving);
            } else {
                // The last, partly used block: its spare lanes see no current.
                b.slide(&lane(new_u), &lane(old_u), &entering, &leaving);
            }
        }
    }

    /// The model's flow for candidate `i`, rad/s.
    pub fn fit(&self, i: usize) -> f64 {
        let (b, l) = self.at(i);
        b.g[l] * b.flow[l] + b.h[l] * b.supply[l]
    }

    /// One least-squares step of every candidate on the equation's left side `y`
    /// (rad/s); returns how many were excited enough to learn.
    pub fn learn(&mut self, y: f64, s: &Step) -> usize {
        self.blocks.iter_mut().map(|b| b.learn(y, s)).sum()
    }

    /// Re-expresses every estimate about a supply `ratio` times the present one.
    pub fn relinearise(&mut self, ratio: f64) {
        for b in self.blocks.iter_mut() {
            for l in 0..LANES {
                // h/g = ratio_i - 1 about the old supply is ratio_i / ratio - 1 about
                // the new.
                let g = b.g[l];
                let h = g * ((1.0 + b.h[l] / g) / ratio - 1.0);
                b.h[l] = h;
                b.ya[l] = b.a[l] * g + b.b[l] * h;
                b.yb[l] = b.b[l] * g + b.d[l] * h;
            }
        }
    }

    /// The candidate with the smallest residual (the shortest dead time of equals).
    pub fn best(&self) -> usize {
        let residuals = self.blocks.iter().flat_map(|b| b.residual).take(self.count);
        // Memory order is the longest dead time first: the last of equals wins.
        let (at, _) = residuals
            .enumerate()
            .fold((0, f64::INFINITY), |(at, least), (j, r)| {
                if r.total_cmp(&least).is_le() {
                    (j, r)
                } else {
                    (at, least)
                }
            });
        self.count - 1 - at
    }
}

/// Up to [`LANES`] values as a lane, zero-padded.
fn lane(values: &[f64]) -> Lane {
    let mut lane = [0.0; LANES];
    lane[..values.len()].copy_from_slice(values);
    lane
}
