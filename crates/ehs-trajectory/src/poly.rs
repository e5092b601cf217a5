//! Degree-7 polynomials in a normalised variable, evaluated with derivatives.

use crate::RefSample;

/// Coefficients `c[k]` of `p(x) = sum c[k] x^k`.
pub(crate) type Poly7 = [f64; 8];

/// `p(x)` and its first three derivatives in `x`, by repeated synthetic division.
pub(crate) fn eval(c: &Poly7, x: f64) -> [f64; 4] {
    // Taylor coefficients of p about x: t[k] = p^(k)(x) / k!.
    let mut t = [c[7], 0.0, 0.0, 0.0];
    for &ck in c[..7].iter().rev() {
        t[3] = t[3] * x + t[2];
        t[2] = t[2] * x + t[1];
        t[1] = t[1] * x + t[0];
        t[0] = t[0] * x + ck;
    }
    [t[0], t[1], 2.0 * t[2], 6.0 * t[3]]
}

/// The time sample `offset + gain * p(x)` where `x = (t - t0) * inv_span_s`, given
/// `d = [p, p', p'', p''']` in `x`.
pub(crate) fn to_sample(d: [f64; 4], offset: f64, gain: f64, inv_span_s: f64) -> RefSample {
    let g1 = gain * inv_span_s;
    let g2 = g1 * inv_span_s;
    let g3 = g2 * inv_span_s;
    RefSample {
        pos_rad: offset + gain * d[0],
        vel_rad_s: g1 * d[1],
        acc_rad_s2: g2 * d[2],
        jerk_rad_s3: g3 * d[3],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_matches_expanded_derivatives() {
        let c = [1.0, -2.0, 0.5, 3.0, -1.0, 0.25, 2.0, -0.75];
        let x: f64 = 0.7;
        let mut expected = [0.0; 4];
        for (k, &ck) in c.iter().enumerate() {
            let k = k as i32;
            expected[0] += ck * x.powi(k);
            if k >= 1 {
                expected[1] += ck * f64::from(k) * x.powi(k - 1);
            }
            if k >= 2 {
                expected[2] += ck * f64::from(k * (k - 1)) * x.powi(k - 2);
            }
            if k >= 3 {
                expected[3] += ck * f64::from(k * (k - 1) * (k - 2)) * x.powi(k - 3);
            }
        }
        let got = eval(&c, x);
        for (g, e) in got.iter().zip(expected) {
            assert!((g - e).abs() < 1e-12, "{got:?} vs {expected:?}");
        }
    }
}
