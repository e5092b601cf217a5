//! A C1 path made C3 by a moving average with a triangular kernel, kept exactly as
//! piecewise quintics.

use crate::extrema::max_abs_on_unit;
use crate::limits::Peaks;
use crate::pchip::Pchip;

/// Breakpoints closer than this are merged, s: the sliver left out changes the path by
/// less than a jump of f'' times its square.
const MERGE_S: f64 = 1e-9;

/// `g(start_s + z / inv_span_s) = sum c[k] z^k` for `z` in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Piece {
    pub(crate) start_s: f64,
    pub(crate) inv_span_s: f64,
    pub(crate) c: [f64; 6],
}

/// The smoothed path `g = f * K` of the interpolant `f` through samples at `times_s`, with
/// the triangular kernel `K(s) = (w - |s|) / w^2` on [-w, w] (`w = half_width_s`).
///
/// `K` is non-negative with unit integral, so `g(t)` is a weighted average of `f` over
/// [t - w, t + w]: it never leaves the range of `f`, and it is constant where `f` is
/// constant over the window. `g'' = (f(t + w) - 2 f(t) + f(t - w)) / w^2`, so `g'''` is
/// the same second difference of `f'`: continuous for a C1 `f`, so `g` is C3. Between the
/// breakpoints `t_i - w, t_i, t_i + w` each term is one cubic of `f`, so `g''` is a cubic
/// and `g` a quintic, built here piece by piece with `g` and `g'` carried across the
/// breakpoints. `g` equals the first sample up to `t_0 - w` and the last from
/// `t_n + w` on. Returns the pieces, which start at `t_0 - w`, and the end `t_n + w`.
pub(crate) fn smooth(f: &Pchip, times_s: &[f64], half_width_s: f64) -> (Vec<Piece>, f64) {
    let w = half_width_s;
    let breakpoints = breakpoints(times_s, w);
    let mut pieces = Vec::with_capacity(breakpoints.len().saturating_sub(1));
    let (mut g, mut g1) = (f.taylor(0, 0.0, 1.0)[0], 0.0);
    for pair in breakpoints.windows(2) {
        let (start_s, end_s) = (pair[0], pair[1]);
        let span_s = end_s - start_s;
        let mid_s = 0.5 * (start_s + end_s);
        // g'' on this piece as a cubic in z: the second difference of f's cubics.
        let mut g2 = [0.0; 4];
        for (offset_s, weight) in [(-w, 1.0), (0.0, -2.0), (w, 1.0)] {
            let piece = f.piece(mid_s + offset_s);
            let t = f.taylor(piece, start_s + offset_s, span_s);
            for (acc, tk) in g2.iter_mut().zip(t) {
                *acc += weight * tk / (w * w);
            }
        }
        let l2 = span_s * span_s;
        let c = [
            g,
            span_s * g1,
            l2 * g2[0] / 2.0,
            l2 * g2[1] / 6.0,
            l2 * g2[2] / 12.0,
            l2 * g2[3] / 20.0,
        ];
        g = c.iter().sum();
        g1 = (c[1] + 2.0 * c[2] + 3.0 * c[3] + 4.0 * c[4] + 5.0 * c[5]) / span_s;
        pieces.push(Piece {
            start_s,
            inv_span_s: 1.0 / span_s,
            c,
        });
    }
    let end_s = breakpoints.last().copied().unwrap_or(0.0);
    (pieces, end_s)
}

/// The sorted union of `t_i - w`, `t_i` and `t_i + w`, near-duplicates merged.
fn breakpoints(times_s: &[f64], w: f64) -> Vec<f64> {
    let lists = [-w, 0.0, w];
    let mut next = [0usize; 3];
    let mut out: Vec<f64> = Vec::with_capacity(3 * times_s.len());
    loop {
        let candidate = (0..3)
            .filter(|&k| next[k] < times_s.len())
            .map(|k| (times_s[next[k]] + lists[k], k))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((t, k)) = candidate else {
            break;
        };
        next[k] += 1;
        if out.last().is_none_or(|&last| t - last >= MERGE_S) {
            out.push(t);
        }
    }
    out
}

/// Peak |g'| and |g''| over the pieces, exact to rounding (from their critical points), in
/// the pieces' own time. The angle range is left empty: it is the samples'.
pub(crate) fn peaks(pieces: &[Piece]) -> Peaks {
    let mut peaks = Peaks::empty();
    for p in pieces {
        let (c, r) = (&p.c, p.inv_span_s);
        let velocity = [c[1], 2.0 * c[2], 3.0 * c[3], 4.0 * c[4], 5.0 * c[5]].map(|v| v * r);
        let acceleration = [2.0 * c[2], 6.0 * c[3], 12.0 * c[4], 20.0 * c[5]].map(|a| a * r * r);
        let (v, zv) = max_abs_on_unit(&velocity);
        let (a, za) = max_abs_on_unit(&acceleration);
        peaks.include_velocity(v, p.start_s + zv / r);
        peaks.include_acceleration(a, p.start_s + za / r);
    }
    peaks
}

/// Peak |g'''| and |g''''| over the pieces, in their own time: the largest of each
/// piece's jerk (a quadratic, from its critical point) and snap (a line, at its ends).
pub(crate) fn higher_peaks(pieces: &[Piece]) -> (f64, f64) {
    let (mut jerk, mut snap) = (0.0_f64, 0.0_f64);
    for p in pieces {
        let (c, r) = (&p.c, p.inv_span_s);
        let (r3, r4) = (r * r * r, r * r * r * r);
        let j = [6.0 * c[3], 24.0 * c[4], 60.0 * c[5]].map(|v| v * r3);
        let s = [24.0 * c[4], 120.0 * c[5]].map(|v| v * r4);
        jerk = jerk.max(max_abs_on_unit(&j).0);
        snap = snap.max(max_abs_on_unit(&s).0);
    }
    (jerk, snap)
}
