//! Linear least squares `y = Phi x + e` by singular value decomposition of the
//! column-scaled regressors, with a covariance that allows for correlated residuals
//! (Newey-West, Bartlett weights), and an affine parametrisation `x = M z + x0` for
//! parameters held at given values or tied to others.

use nalgebra::{DMatrix, DVector};

/// Two-sided 95 % quantile of the normal distribution.
pub const Z95: f64 = 1.959_964;
/// The residual counts as uncorrelated beyond the lag where its autocorrelation first
/// falls below this.
const CORRELATION_FLOOR: f64 = 0.1;
/// The covariance sums residual products up to this many correlation lags.
const HAC_LAGS_PER_CORRELATION_LAG: usize = 3;
/// Largest lag searched for the residual's correlation, samples.
const MAX_CORRELATION_LAG: usize = 2000;
/// Singular values below this fraction of the largest count as zero.
const RANK_TOLERANCE: f64 = 1e-13;
/// Most implicit-shift QR sweeps of one SVD (LAPACK's bound, 6 n^2, for the five columns
/// of the largest regression): nalgebra's own `svd` sweeps until it converges, which on
/// numbers near overflow is never. Past it the solve fails (None).
pub const MAX_SVD_ITERATIONS: usize = 6 * 5 * 5;
/// Convergence tolerance of the SVD (nalgebra's default).
pub const SVD_EPS: f64 = 5.0 * f64::EPSILON;
/// Variance given to a direction the data do not excite, in column-scaled units (where a
/// parameter's value is of the order of its column's norm).
const UNEXCITED_VARIANCE: f64 = 1e30;

/// A least-squares estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// The parameters.
    pub x: DVector<f64>,
    /// Their covariance (infinite variance along directions the data do not excite are
    /// represented by very large values).
    pub cov: DMatrix<f64>,
    /// Sum of squared residuals.
    pub rss: f64,
    /// Root mean square residual.
    pub residual_rms: f64,
    /// Equations (rows).
    pub samples: usize,
    /// Condition number of the column-scaled regressors of the free parameters
    /// (infinite if some direction is not excited at all).
    pub condition: f64,
    /// Lag at which the residual's autocorrelation first falls below 0.1, samples
    /// (1: uncorrelated).
    pub correlation_lag: usize,
}

impl Fit {
    /// Standard deviation of parameter `i`.
    pub fn std(&self, i: usize) -> f64 {
        self.cov[(i, i)].max(0.0).sqrt()
    }

    /// Half-width of the 95 % interval of parameter `i`.
    pub fn half_width(&self, i: usize) -> f64 {
        Z95 * self.std(i)
    }

    /// Correlation coefficient of parameters `i` and `j` (0 if either is held).
    pub fn correlation(&self, i: usize, j: usize) -> f64 {
        let d = self.std(i) * self.std(j);
        if d > 0.0 { self.cov[(i, j)] / d } else { 0.0 }
    }
}

/// Solves `y = Phi x + e`; None if there are no more equations than unknowns or the
/// numbers are not finite.
pub fn solve(phi: &DMatrix<f64>, y: &DVector<f64>) -> Option<Fit> {
    let p = phi.ncols();
    solve_affine(phi, y, &DMatrix::identity(p, p), &DVector::zeros(p))
}

/// The parameters of `y = Phi x + e` alone, without the covariance (a Gauss-Newton
/// step needs no interval); None as [`solve`].
pub fn parameters(phi: &DMatrix<f64>, y: &DVector<f64>) -> Option<DVector<f64>> {
    let p = phi.ncols();
    let m = DMatrix::identity(p, p);
    Solution::new(phi, y, &m, &DVector::zeros(p)).map(|s| s.z)
}

/// The least-squares solution in `z` of `rhs = A z + e`, `A = Phi M`, by the SVD of
/// the column-scaled `A`.
struct Solution {
    /// `A` with unit columns.
    scaled: DMatrix<f64>,
    /// The inverse column scales, diagonal.
    unscale: DMatrix<f64>,
    /// The SVD of `scaled`.
    svd: nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>,
    /// Singular values at or below it count as zero.
    floor: f64,
    /// The solution.
    z: DVector<f64>,
    /// The residual.
    e: DVector<f64>,
}

impl Solution {
    fn new(
        phi: &DMatrix<f64>,
        y: &DVector<f64>,
        m: &DMatrix<f64>,
        x0: &DVector<f64>,
    ) -> Option<Self> {
        let n = phi.nrows();
        let q = m.ncols();
        if phi.ncols() != m.nrows() || m.nrows() != x0.len() || y.len() != n {
            return None;
        }
        let rhs = y - phi * x0;
        if n <= q || !rhs.iter().all(|v| v.is_finite()) || !phi.iter().all(|v| v.is_finite()) {
            return None;
        }
        let a = phi * m;
        let scale = a.column_iter().map(|c| {
            let s = c.norm();
            if s > 0.0 { 1.0 / s } else { 1.0 }
        });
        let unscale = DMatrix::from_diagonal(&DVector::from_iterator(q, scale));
        let scaled = &a * &unscale;
        let svd = scaled
            .clone()
            .try_svd(true, true, SVD_EPS, MAX_SVD_ITERATIONS)?;
        let (u, v_t) = (svd.u.as_ref()?, svd.v_t.as_ref()?);
        let floor = (svd.singular_values.max() * RANK_TOLERANCE).max(f64::MIN_POSITIVE);
        let inv = svd
            .singular_values
            .map(|s| if s > floor { 1.0 / s } else { 0.0 });
        let zs = v_t.transpose() * DMatrix::from_diagonal(&inv) * (u.transpose() * &rhs);
        let z = &unscale * zs;
        let e = &rhs - &a * &z;
        Some(Self {
            scaled,
            unscale,
            svd,
            floor,
            z,
            e,
        })
    }
}

/// Solves `y = Phi (M z + x0) + e` for `z` and returns the fit of `x = M z + x0` (a
/// parameter with a zero row in `M` is held at its `x0`); None if the dimensions do not
/// match, there are no more equations than unknowns, a number is not finite or the SVD
/// does not converge in [`MAX_SVD_ITERATIONS`] sweeps.
pub fn solve_affine(
    phi: &DMatrix<f64>,
    y: &DVector<f64>,
    m: &DMatrix<f64>,
    x0: &DVector<f64>,
) -> Option<Fit> {
    let sol = Solution::new(phi, y, m, x0)?;
    let (svd, floor, unscale) = (&sol.svd, sol.floor, &sol.unscale);
    let v_t = svd.v_t.as_ref()?;
    let s_max = svd.singular_values.max();
    let s_min = svd.singular_values.min();
    let rss = sol.e.norm_squared();
    let lag = correlation_lag(&sol.e);
    // (A'A)^-1 in scaled coordinates, with unexcited directions given a huge variance.
    let inv2 = svd.singular_values.map(|s| 1.0 / s.max(floor).powi(2));
    let p_inv = v_t.transpose() * DMatrix::from_diagonal(&inv2) * v_t;
    let meat = long_run_covariance(&sol.scaled, &sol.e, lag * HAC_LAGS_PER_CORRELATION_LAG);
    // Directions the data do not excite at all: a variance no estimate could meet.
    let null = svd
        .singular_values
        .map(|s| if s > floor { 0.0 } else { UNEXCITED_VARIANCE });
    let unknown = v_t.transpose() * DMatrix::from_diagonal(&null) * v_t;
    let cov_z = unscale * (&p_inv * meat * &p_inv + unknown) * unscale;
    let n = phi.nrows();
    Some(Fit {
        x: m * &sol.z + x0,
        cov: m * cov_z * m.transpose(),
        rss,
        residual_rms: (rss / n as f64).sqrt(),
        samples: n,
        condition: if s_min > floor {
            s_max / s_min
        } else {
            f64::INFINITY
        },
        correlation_lag: lag,
    })
}

/// First lag at which the autocorrelation of `e` falls below [`CORRELATION_FLOOR`]
/// (at least 1, at most a quarter of the samples or [`MAX_CORRELATION_LAG`]).
pub fn correlation_lag(e: &DVector<f64>) -> usize {
    let n = e.len();
    let e0 = e.norm_squared();
    let max = (n / 4).clamp(1, MAX_CORRELATION_LAG);
    if e0 == 0.0 {
        return 1;
    }
    (1..=max)
        .find(|&l| e.rows(l, n - l).dot(&e.rows(0, n - l)) / e0 < CORRELATION_FLOOR)
        .unwrap_or(max)
}

/// Newey-West estimate of `sum_k sum_j e_k e_j a_k a_j'` (rows `a_k` of `a`) with
/// Bartlett weights `1 - |k - j|/(lags + 1)`, as `sum_t s_t s_t' / (lags + 1)` over the
/// sums `s_t` of `e_j a_j` over `t - lags <= j <= t` (zero outside the data): every pair
/// at distance d < lags + 1 shares lags + 1 - d of the windows. O(rows) at any lag.
fn long_run_covariance(a: &DMatrix<f64>, e: &DVector<f64>, lags: usize) -> DMatrix<f64> {
    let (n, q) = a.shape();
    let lags = lags.min(n.saturating_sub(1));
    let mut window = DVector::zeros(q);
    let mut s = DMatrix::zeros(q, q);
    for t in 0..n + lags {
        if t < n {
            for j in 0..q {
                window[j] += e[t] * a[(t, j)];
            }
        }
        if let Some(old) = t.checked_sub(lags + 1) {
            for j in 0..q {
                window[j] -= e[old] * a[(old, j)];
            }
        }
        s.ger(1.0, &window, &window, 1.0);
    }
    s / (lags + 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn problem(n: usize, x: &[f64], noise: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
        let phi = DMatrix::from_fn(n, 3, |k, j| {
            let t = k as f64 * 1e-2;
            match j {
                0 => (t * 1.3).sin(),
                1 => 1e6 * (t * 0.7).cos(),
                _ => 1e-3,
            }
        });
        let y = &phi * DVector::from_column_slice(x) + DVector::from_column_slice(noise);
        (phi, y)
    }

    #[test]
    fn recovers_the_parameters_exactly_without_noise() {
        let x = [2.0, -3e-6, 40.0];
        let (phi, y) = problem(500, &x, &[0.0; 500]);
        let fit = solve(&phi, &y).unwrap();
        for (got, want) in fit.x.iter().zip(x) {
            assert!((got - want).abs() <= 1e-9 * want.abs(), "{got} vs {want}");
        }
        assert!(fit.rss < 1e-20 && fit.condition < 10.0, "{fit:?}");
    }

    #[test]
    fn intervals_cover_the_truth_at_their_level_with_correlated_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let x = [2.0, -3e-6, 40.0];
        let (mut covered, mut white_covered, trials) = (0, 0, 300);
        for _ in 0..trials {
            // Moving-average noise over 10 samples: correlated as a windowed equation's.
            let w: Vec<f64> = (0..1010).map(|_| StandardNormal.sample(&mut rng)).collect();
            let noise: Vec<f64> = (0..1000)
                .map(|k| w[k..k + 10].iter().sum::<f64>() * 0.01)
                .collect();
            let (phi, y) = problem(1000, &x, &noise);
            let fit = solve(&phi, &y).unwrap();
            assert!(fit.correlation_lag >= 5, "{}", fit.correlation_lag);
            covered += usize::from((fit.x[0] - x[0]).abs() <= fit.half_width(0));
            // The same with the textbook (white residual) covariance.
            let sigma2 = fit.rss / (1000.0 - 3.0);
            let white = (sigma2 * (phi.transpose() * &phi).try_inverse().unwrap()[(0, 0)]).sqrt();
            white_covered += usize::from((fit.x[0] - x[0]).abs() <= Z95 * white);
        }
        let rate = covered as f64 / trials as f64;
        let white_rate = white_covered as f64 / trials as f64;
        assert!((0.88..=0.99).contains(&rate), "coverage {rate}");
        assert!(
            white_rate < 0.8,
            "the white formula is too narrow here: {white_rate}"
        );
    }

    #[test]
    fn held_and_tied_parameters_keep_their_values() {
        let x = [2.0, -3e-6, 40.0];
        let (phi, y) = problem(400, &x, &[0.0; 400]);
        // x2 held at 40, x1 = -1.5e-6 * x0.
        let m = DMatrix::from_row_slice(3, 1, &[1.0, -1.5e-6, 0.0]);
        let x0 = DVector::from_column_slice(&[0.0, 0.0, 40.0]);
        let fit = solve_affine(&phi, &y, &m, &x0).unwrap();
        assert!(
            (fit.x[0] - 2.0).abs() < 1e-9 && (fit.x[2] - 40.0).abs() < 1e-12,
            "{fit:?}"
        );
        assert!((fit.x[1] + 3e-6).abs() < 1e-15);
        assert_eq!(fit.std(2), 0.0);
        assert!((fit.correlation(0, 1) + 1.0).abs() < 1e-9);
    }

    #[test]
    fn an_unexcited_direction_is_infinitely_ill_conditioned() {
        // Column 2 is a multiple of column 0.
        let phi = DMatrix::from_fn(100, 2, |k, _| (k as f64).sin());
        let y = phi.column(0).into_owned();
        let fit = solve(&phi, &y).unwrap();
        assert!(fit.condition.is_infinite());
        assert!(fit.std(0) > 1e6 * fit.x[0].abs().max(1.0), "{fit:?}");
        assert!(solve(&DMatrix::zeros(2, 2), &DVector::zeros(2)).is_none());
    }

    #[test]
    fn the_windowed_long_run_covariance_is_the_bartlett_sum() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let a = DMatrix::from_fn(200, 3, |_, _| StandardNormal.sample(&mut rng));
        let e = DVector::from_fn(200, |_, _| StandardNormal.sample(&mut rng));
        for lags in [0, 1, 7, 199, 500] {
            let mut g = a.clone();
            for (mut row, &ek) in g.row_iter_mut().zip(e.iter()) {
                row *= ek;
            }
            let mut want = g.transpose() * &g;
            for l in 1..=lags.min(199) {
                let w = 1.0 - l as f64 / (lags.min(199) as f64 + 1.0);
                let gamma = g.rows(l, 200 - l).transpose() * g.rows(0, 200 - l);
                want += (&gamma + gamma.transpose()) * w;
            }
            let got = long_run_covariance(&a, &e, lags);
            assert!(
                (&got - &want).norm() < 1e-10 * want.norm(),
                "{lags}: {got} vs {want}"
            );
        }
    }
}
