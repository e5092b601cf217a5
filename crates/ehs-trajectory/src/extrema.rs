//! Largest |p(z)| of a low-degree polynomial on [0, 1], from its critical points.

/// Highest degree handled.
const MAX_DEGREE: usize = 4;
/// Bisection steps: [0, 1] down to 2^-60.
const BISECTIONS: u32 = 60;

/// `p(z)` for coefficients `p[k]` of `z^k`.
fn eval(p: &[f64], z: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &c| acc * z + c)
}

/// The roots of `p` (degree <= [`MAX_DEGREE`]) in (0, 1), ascending: each interval between
/// the roots of `p'` is monotone, so a sign change there brackets exactly one root, found by
/// bisection. Returns the roots and their number.
fn roots_on_unit(p: &[f64]) -> ([f64; MAX_DEGREE], usize) {
    let mut roots = [0.0; MAX_DEGREE];
    match p.len() {
        0 | 1 => return (roots, 0),
        2 => {
            let z = -p[0] / p[1];
            return if z > 0.0 && z < 1.0 {
                roots[0] = z;
                (roots, 1)
            } else {
                (roots, 0)
            };
        }
        _ => {}
    }
    let mut dp = [0.0; MAX_DEGREE];
    for (k, c) in p.iter().enumerate().skip(1) {
        dp[k - 1] = k as f64 * c;
    }
    let (critical, m) = roots_on_unit(&dp[..p.len() - 1]);
    let mut count = 0;
    let mut a = 0.0;
    for &b in critical[..m].iter().chain(std::iter::once(&1.0)) {
        let (fa, fb) = (eval(p, a), eval(p, b));
        if fa * fb < 0.0 && count < MAX_DEGREE {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (lo + hi);
                if eval(p, mid) * fa > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            roots[count] = 0.5 * (lo + hi);
            count += 1;
        }
        a = b;
    }
    (roots, count)
}

/// The largest `|p(z)|` for `z` in [0, 1] and the `z` where it is reached, for `p` of degree
/// <= [`MAX_DEGREE`] (coefficients of `z^k`, lowest first).
pub(crate) fn max_abs_on_unit(p: &[f64]) -> (f64, f64) {
    let mut dp = [0.0; MAX_DEGREE];
    for (k, c) in p.iter().enumerate().skip(1) {
        dp[k - 1] = k as f64 * c;
    }
    let (critical, m) = roots_on_unit(&dp[..p.len().saturating_sub(1)]);
    let mut best = (eval(p, 0.0).abs(), 0.0);
    for &z in critical[..m].iter().chain(std::iter::once(&1.0)) {
        let v = eval(p, z).abs();
        if v > best.0 {
            best = (v, z);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_an_interior_extremum() {
        // z (z - 1.1): minimum -0.3025 at z = 0.55.
        let (v, z) = max_abs_on_unit(&[0.0, -1.1, 1.0]);
        assert!(
            (v - 0.3025).abs() < 1e-12 && (z - 0.55).abs() < 1e-9,
            "{v} {z}"
        );
    }

    #[test]
    fn agrees_with_a_brute_force_search() {
        let cases: [&[f64]; 6] = [
            &[0.24, -1.1, 1.0],
            &[9.0, -96.0, 352.0, -512.0, 256.0],
            &[0.0, 2.25, -6.0, 4.0],
            &[0.1, -3.0, 14.0, -20.0, 9.0],
            &[-0.5],
            &[0.0; 5],
        ];
        for p in cases {
            let (v, z) = max_abs_on_unit(p);
            let brute = (0..=100_000)
                .map(|i| eval(p, f64::from(i) / 100_000.0).abs())
                .fold(0.0, f64::max);
            assert!((v - brute).abs() < 1e-8, "{p:?}: {v} vs {brute}");
            assert!((0.0..=1.0).contains(&z) && eval(p, z).abs() == v, "{p:?}");
        }
    }
}
