//! Recorded or hand-made angle paths loaded from CSV.

use std::path::Path;

use crate::error::angle_within_limit;
use crate::poly::{self, Poly7, to_sample};
use crate::{MAX_ANGLE_DEG, RefSample, Trajectory, TrajectoryError, domain_time};

/// Required header line.
const HEADER: [&str; 2] = ["time_s", "angle_rad"];
/// Fewest data rows: the cubic through four points is the lowest order that gives a jerk.
const MIN_ROWS: usize = 4;
/// Number of samples in the local polynomial that estimates derivatives at a knot.
const WINDOW: usize = 5;
/// Smallest time step between rows; it keeps the derivative estimates finite.
const MIN_STEP_S: f64 = 1e-6;

/// A path through CSV samples `time_s,angle_rad`, interpolated with three continuous
/// derivatives.
///
/// The interpolant is a piecewise septic (degree-7) Hermite spline: it passes through every
/// sample, and at each sample takes its velocity, acceleration and jerk from the
/// interpolating quartic through the five nearest samples (the cubic through all four when
/// the file has four rows). Both ends of every interval match those four values, so the
/// curve is C3; it is local (a sample only shapes its neighbourhood), and the error for
/// smooth data shrinks like h^5 in the sample spacing h. The interpolant follows noise
/// faithfully and the derivatives amplify it: filter recorded data before use.
///
/// Before the first and after the last sample the path holds that angle. The last sample is
/// taken at rest (zero velocity, acceleration and jerk) so that the hold is C3-smooth; so is
/// the first when the file starts after `t = 0`. A path that does not end at rest bends in
/// its last interval to come to rest there.
///
/// File format: a header line exactly `time_s,angle_rad` (spaces around fields allowed),
/// then at least 4 rows of two numbers; times finite, `>= 0`, strictly increasing and at
/// least 1 µs apart; angles finite and within ±120 deg. Blank lines are skipped; quoting
/// and comments are not supported.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvPath {
    first: Knot,
    last: Knot,
    segments: Vec<Segment>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Knot {
    time_s: f64,
    angle_rad: f64,
}

/// One interval: `theta(t) = p((t - start_s) * inv_span_s)`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    start_s: f64,
    inv_span_s: f64,
    coefficients: Poly7,
}

impl CsvPath {
    /// Reads and parses the CSV file at `path`; errors name the file (and the line).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, TrajectoryError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        match std::fs::read_to_string(path) {
            Ok(text) => Self::parse(&file, &text),
            Err(error) => Err(TrajectoryError::Io { file, error }),
        }
    }

    /// Parses CSV `text`; `source` names it in error messages (usually the file path).
    pub fn parse(source: &str, text: &str) -> Result<Self, TrajectoryError> {
        let (times, angles) = parse_rows(source, text)?;
        Ok(Self::through(&times, &angles))
    }

    /// The interpolant through validated samples (at least [`MIN_ROWS`], increasing times).
    fn through(times: &[f64], angles: &[f64]) -> Self {
        let n = times.len();
        let knot_data = |i: usize| {
            let at_rest = i == n - 1 || (i == 0 && times[0] > 0.0);
            let d = if at_rest {
                [0.0; 3]
            } else {
                local_derivatives(times, angles, i)
            };
            [angles[i], d[0], d[1], d[2]]
        };
        let mut segments = Vec::with_capacity(n - 1);
        let mut left = knot_data(0);
        for i in 0..n - 1 {
            let right = knot_data(i + 1);
            let span_s = times[i + 1] - times[i];
            segments.push(Segment {
                start_s: times[i],
                inv_span_s: 1.0 / span_s,
                coefficients: septic_hermite(left, right, span_s),
            });
            left = right;
        }
        Self {
            first: Knot {
                time_s: times[0],
                angle_rad: angles[0],
            },
            last: Knot {
                time_s: times[n - 1],
                angle_rad: angles[n - 1],
            },
            segments,
        }
    }
}

impl Trajectory for CsvPath {
    fn sample(&self, t_s: f64) -> RefSample {
        let t_s = domain_time(t_s);
        if t_s >= self.last.time_s {
            return RefSample::at_rest(self.last.angle_rad);
        }
        let started = self.segments.partition_point(|s| s.start_s <= t_s);
        match started.checked_sub(1).map(|i| &self.segments[i]) {
            None => RefSample::at_rest(self.first.angle_rad),
            Some(seg) => {
                let x = (t_s - seg.start_s) * seg.inv_span_s;
                to_sample(poly::eval(&seg.coefficients, x), 0.0, 1.0, seg.inv_span_s)
            }
        }
    }

    /// The time of the last sample.
    fn nominal_duration_s(&self) -> f64 {
        self.last.time_s
    }
}

/// Validated `(times, angles)` of a CSV text.
fn parse_rows(source: &str, text: &str) -> Result<(Vec<f64>, Vec<f64>), TrajectoryError> {
    let line_error = |line: usize, reason: String| TrajectoryError::CsvLine {
        file: source.to_owned(),
        line,
        reason,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty());

    let Some((line, header)) = lines.next() else {
        return Err(TrajectoryError::CsvFile {
            file: source.to_owned(),
            reason: format!("empty, expected the header `{}`", HEADER.join(",")),
        });
    };
    let header = header.trim_start_matches('\u{feff}');
    if !fields_are(header, HEADER) {
        return Err(line_error(
            line,
            format!("header must be `{}`, got `{header}`", HEADER.join(",")),
        ));
    }

    let mut times: Vec<f64> = Vec::new();
    let mut angles = Vec::new();
    for (line, row) in lines {
        let mut fields = row.split(',').map(str::trim);
        let (Some(time), Some(angle), None) = (fields.next(), fields.next(), fields.next()) else {
            let count = row.split(',').count();
            return Err(line_error(
                line,
                format!("expected 2 fields `time_s,angle_rad`, got {count}"),
            ));
        };
        let time_s = parse_number(time, HEADER[0]).map_err(|r| line_error(line, r))?;
        let angle_rad = parse_number(angle, HEADER[1]).map_err(|r| line_error(line, r))?;
        if time_s < 0.0 {
            return Err(line_error(
                line,
                format!("time_s must be >= 0, got {time_s}"),
            ));
        }
        if let Some(&previous_s) = times.last() {
            if time_s <= previous_s {
                return Err(line_error(
                    line,
                    format!("time_s not increasing ({time_s} after {previous_s})"),
                ));
            }
            if time_s - previous_s < MIN_STEP_S {
                return Err(line_error(
                    line,
                    format!("time_s step below {MIN_STEP_S} s ({time_s} after {previous_s})"),
                ));
            }
        }
        if !angle_within_limit(angle_rad) {
            return Err(line_error(
                line,
                format!(
                    "angle_rad must be within ±{MAX_ANGLE_DEG} deg ({:.4} rad), got {angle_rad}",
                    MAX_ANGLE_DEG.to_radians()
                ),
            ));
        }
        times.push(time_s);
        angles.push(angle_rad);
    }
    if times.len() < MIN_ROWS {
        return Err(TrajectoryError::CsvFile {
            file: source.to_owned(),
            reason: format!("needs at least {MIN_ROWS} data rows, got {}", times.len()),
        });
    }
    Ok((times, angles))
}

/// Whether the comma-separated `line` consists of exactly `expected` (fields trimmed).
fn fields_are(line: &str, expected: [&str; 2]) -> bool {
    line.split(',').map(str::trim).eq(expected)
}

/// A finite number in `field` of column `column`, or the reason why not.
fn parse_number(field: &str, column: &str) -> Result<f64, String> {
    match field.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("{column} must be finite, got {v}")),
        Err(_) => Err(format!("{column} is not a number: `{field}`")),
    }
}

/// Velocity, acceleration and jerk at sample `i` from the interpolating polynomial through
/// the `WINDOW` nearest samples (all of them if there are fewer).
fn local_derivatives(times: &[f64], angles: &[f64], i: usize) -> [f64; 3] {
    let n = times.len();
    let w = n.min(WINDOW);
    let lo = i.saturating_sub(WINDOW / 2).min(n - w);
    let ts = &times[lo..lo + w];
    // Newton divided differences, in place.
    let mut c = [0.0; WINDOW];
    c[..w].copy_from_slice(&angles[lo..lo + w]);
    for order in 1..w {
        for k in (order..w).rev() {
            c[k] = (c[k] - c[k - 1]) / (ts[k] - ts[k - order]);
        }
    }
    // Expand the Newton form in powers of (t - times[i]): p <- p * (d - e_k) + c_k.
    let mut p = [0.0; WINDOW];
    p[0] = c[w - 1];
    for k in (0..w - 1).rev() {
        let e = ts[k] - times[i];
        for m in (1..WINDOW).rev() {
            p[m] = p[m - 1] - e * p[m];
        }
        p[0] = c[k] - e * p[0];
    }
    [p[1], 2.0 * p[2], 6.0 * p[3]]
}

/// The degree-7 polynomial in `x = (t - t0) / span_s` on [0, 1] matching value, velocity,
/// acceleration and jerk `[y, v, a, j]` at both ends.
fn septic_hermite(left: [f64; 4], right: [f64; 4], span_s: f64) -> Poly7 {
    let h = span_s;
    let (h2, h3) = (h * h, h * h * h);
    let c0 = left[0];
    let c1 = left[1] * h;
    let c2 = left[2] * h2 / 2.0;
    let c3 = left[3] * h3 / 6.0;
    // What the cubic part leaves unmatched at x = 1, for p, p', p'', p'''.
    let r0 = right[0] - (c0 + c1 + c2 + c3);
    let r1 = right[1] * h - (c1 + 2.0 * c2 + 3.0 * c3);
    let r2 = right[2] * h2 - (2.0 * c2 + 6.0 * c3);
    let r3 = right[3] * h3 - 6.0 * c3;
    // Inverse of the 4x4 system for c4..c7 ([1 1 1 1; 4 5 6 7; 12 20 30 42; 24 60 120 210]).
    [
        c0,
        c1,
        c2,
        c3,
        35.0 * r0 - 15.0 * r1 + 2.5 * r2 - r3 / 6.0,
        -84.0 * r0 + 39.0 * r1 - 7.0 * r2 + 0.5 * r3,
        70.0 * r0 - 34.0 * r1 + 6.5 * r2 - 0.5 * r3,
        -20.0 * r0 + 10.0 * r1 - 2.0 * r2 + r3 / 6.0,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn septic_hermite_matches_both_ends() {
        let left = [0.3, -1.0, 2.0, 5.0];
        let right = [-0.2, 0.5, -3.0, 1.0];
        let h = 0.02;
        let c = septic_hermite(left, right, h);
        for (x, expected) in [(0.0, left), (1.0, right)] {
            let s = to_sample(poly::eval(&c, x), 0.0, 1.0, 1.0 / h);
            let got = [s.pos_rad, s.vel_rad_s, s.acc_rad_s2, s.jerk_rad_s3];
            // The jerk comes out of a cancellation among coefficients ~100x larger than
            // `h^3 * j`: absolute rounding of order 1e-7 rad/s^3 here.
            for (g, e) in got.iter().zip(expected) {
                assert!(
                    (g - e).abs() < 1e-6 * (1.0 + e.abs()),
                    "{got:?} vs {expected:?}"
                );
            }
        }
    }

    #[test]
    fn local_derivatives_are_exact_for_a_quartic() {
        let f = |t: f64| 0.1 + 0.5 * t - 0.3 * t * t + 0.2 * t.powi(3) - 0.05 * t.powi(4);
        let times = [0.0, 0.13, 0.3, 0.41, 0.6, 0.75, 0.9];
        let angles = times.map(f);
        for (i, &t) in times.iter().enumerate() {
            let d = local_derivatives(&times, &angles, i);
            let expected = [
                0.5 - 0.6 * t + 0.6 * t * t - 0.2 * t.powi(3),
                -0.6 + 1.2 * t - 0.6 * t * t,
                1.2 - 1.2 * t,
            ];
            for (g, e) in d.iter().zip(expected) {
                assert!((g - e).abs() < 1e-9, "{i}: {d:?} vs {expected:?}");
            }
        }
    }
}
