//! Data preparation: finite runs, padded axis ranges and per-pixel decimation.

use std::ops::Range;

use crate::Panel;

/// Fraction of the data span added on each side of an axis.
const PAD_FRACTION: f64 = 0.05;

/// Axis range used when a panel has no finite point.
const EMPTY_RANGE: Range<f64> = 0.0..1.0;

/// A point in data coordinates.
pub(crate) type Point = (f64, f64);

/// A panel reduced to what drawing needs.
pub(crate) struct PreparedPanel<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub x_range: Range<f64>,
    pub y_range: Range<f64>,
    pub series: Vec<PreparedSeries<'a>>,
}

/// A series split into unbroken runs of finite points.
pub(crate) struct PreparedSeries<'a> {
    pub label: &'a str,
    pub runs: Vec<Vec<Point>>,
}

/// Splits every series into finite runs and computes padded axis ranges per panel.
pub(crate) fn prepare<'a>(panels: &'a [Panel<'a>]) -> Vec<PreparedPanel<'a>> {
    panels
        .iter()
        .map(|panel| {
            let series: Vec<PreparedSeries<'a>> = panel
                .series
                .iter()
                .map(|s| PreparedSeries {
                    label: s.label,
                    runs: finite_runs(s.x, s.y),
                })
                .collect();
            let points = || series.iter().flat_map(|s| s.runs.iter().flatten());
            PreparedPanel {
                title: panel.title,
                x_label: panel.x_label,
                y_label: panel.y_label,
                x_range: padded_range(points().map(|p| p.0)),
                y_range: padded_range(points().map(|p| p.1)),
                series,
            }
        })
        .collect()
}

/// Maximal runs of consecutive points whose coordinates are both finite.
fn finite_runs(x: &[f64], y: &[f64]) -> Vec<Vec<Point>> {
    let mut runs = Vec::new();
    let mut current = Vec::new();
    for (&px, &py) in x.iter().zip(y) {
        if px.is_finite() && py.is_finite() {
            current.push((px, py));
        } else if !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs
}

/// Range covering `values` (all finite) padded by [`PAD_FRACTION`] of the span on each side.
///
/// A (nearly) constant series is padded by 5% of its magnitude (±1 around zero) and no values
/// give [`EMPTY_RANGE`], so the result always has a positive width that plotters can place
/// ticks on. Values beyond ±MAX/2 (physically meaningless) fall outside the range and are
/// clipped when drawn.
fn padded_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    /// Spans below this fraction of the magnitude are too fine for f64 tick placement.
    const MIN_RELATIVE_SPAN: f64 = 1e-12;
    /// Magnitudes below this are drawn as zero.
    const TINY: f64 = 1e-200;

    let Some((lo, hi)) = values.fold(None, |acc: Option<(f64, f64)>, v| {
        Some(acc.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))))
    }) else {
        return EMPTY_RANGE;
    };
    let magnitude = lo.abs().max(hi.abs());
    // Scaling before subtracting keeps the margin finite even for spans near f64::MAX.
    let span_margin = hi * PAD_FRACTION - lo * PAD_FRACTION;
    let margin = if magnitude <= TINY {
        1.0
    } else if span_margin > magnitude * (MIN_RELATIVE_SPAN * PAD_FRACTION) {
        span_margin
    } else {
        magnitude * PAD_FRACTION
    };
    // plotters needs a finite span (`end - start`), so keep each end within ±MAX/2.
    let start = (lo - margin).max(f64::MIN / 2.0);
    let end = (hi + margin).min(f64::MAX / 2.0);
    if start < end { start..end } else { EMPTY_RANGE }
}

/// Tick label for `value` on an axis spanning `range` with ticks `step` apart, with just
/// enough digits to tell neighbouring ticks apart.
pub(crate) fn tick_label(value: f64, range: &Range<f64>, step: f64) -> String {
    let magnitude = range.start.abs().max(range.end.abs());
    // Ticks that should be zero often come out as ±1e-17; print them as 0.
    let value = if value.abs() < step * 1e-6 {
        0.0
    } else {
        value
    };
    // The tolerance keeps a step of 10^k with rounding noise from gaining a digit.
    let step_exp = (step.log10() + 1e-6).floor();
    let precision = (magnitude.log10().floor() - step_exp).max(0.0);
    if !(1e-3..1e6).contains(&magnitude) && precision <= 6.0 {
        if value == 0.0 {
            "0".to_owned()
        } else {
            format!("{value:.*e}", precision as usize)
        }
    } else {
        format!("{value:.*}", (-step_exp).clamp(0.0, 17.0) as usize)
    }
}

/// Corner of a chart's plotting area.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Corner {
    UpperRight,
    UpperLeft,
    LowerRight,
    LowerLeft,
}

/// The corner (in that preference order on ties) with the fewest data points under where the
/// legend box goes, so the legend hides as little data as possible.
pub(crate) fn quietest_corner(panel: &PreparedPanel<'_>) -> Corner {
    /// Fraction of the axis span a legend box is assumed to cover.
    const BOX_X: f64 = 0.4;
    const BOX_Y: f64 = 0.3;
    let (x, y) = (&panel.x_range, &panel.y_range);
    let fx = |v: f64| (v - x.start) / (x.end - x.start);
    let fy = |v: f64| (v - y.start) / (y.end - y.start);
    let mut counts = [0usize; 4];
    for &(px, py) in panel.series.iter().flat_map(|s| s.runs.iter().flatten()) {
        let (u, v) = (fx(px), fy(py));
        let right = u >= 1.0 - BOX_X;
        let left = u <= BOX_X;
        let upper = v >= 1.0 - BOX_Y;
        let lower = v <= BOX_Y;
        counts[0] += usize::from(upper && right);
        counts[1] += usize::from(upper && left);
        counts[2] += usize::from(lower && right);
        counts[3] += usize::from(lower && left);
    }
    let corners = [
        Corner::UpperRight,
        Corner::UpperLeft,
        Corner::LowerRight,
        Corner::LowerLeft,
    ];
    // `min_by_key` keeps the first minimum, i.e. the preferred corner on ties.
    corners
        .into_iter()
        .zip(counts)
        .min_by_key(|&(_, n)| n)
        .map_or(Corner::UpperRight, |(c, _)| c)
}

/// Reduces a polyline to at most four points (first, min, max, last) per run of consecutive
/// points falling in the same one of `columns` pixel columns across `x_range`. The line looks
/// the same and keeps every peak, while sorted `x` costs at most four points per column.
pub(crate) fn decimate(points: &[Point], x_range: &Range<f64>, columns: u32) -> Vec<Point> {
    let columns = columns.max(1);
    if points.len() <= 4 * columns as usize {
        return points.to_vec();
    }
    let scale = f64::from(columns) / (x_range.end - x_range.start);
    // Float-to-int `as` saturates, which is what we want for points outside the range.
    let column = |p: &Point| ((p.0 - x_range.start) * scale).floor() as i64;

    let mut out = Vec::with_capacity(4 * columns as usize);
    let mut start = 0;
    while start < points.len() {
        let col = column(&points[start]);
        let (mut lo, mut hi, mut end) = (start, start, start + 1);
        while end < points.len() && column(&points[end]) == col {
            if points[end].1 < points[lo].1 {
                lo = end;
            }
            if points[end].1 > points[hi].1 {
                hi = end;
            }
            end += 1;
        }
        let mut keep = [start, lo, hi, end - 1];
        keep.sort_unstable();
        let mut last = None;
        for i in keep {
            if last != Some(i) {
                out.push(points[i]);
                last = Some(i);
            }
        }
        start = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(values: &[f64]) -> Range<f64> {
        padded_range(values.iter().copied())
    }

    #[test]
    fn range_pads_five_percent_of_span() {
        let r = range(&[2.0, -1.0, 9.0]);
        assert!((r.start - -1.5).abs() < 1e-12, "{r:?}");
        assert!((r.end - 9.5).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn constant_and_empty_ranges_have_positive_width() {
        let r = range(&[4.0, 4.0]);
        assert!(
            (r.start - 3.8).abs() < 1e-12 && (r.end - 4.2).abs() < 1e-12,
            "{r:?}"
        );
        assert_eq!(range(&[0.0]), -1.0..1.0);
        assert_eq!(range(&[]), EMPTY_RANGE);
        let tiny = range(&[1e-320]);
        assert!(tiny.start < tiny.end, "{tiny:?}");
    }

    #[test]
    fn nearly_constant_large_values_are_padded_by_magnitude() {
        let r = range(&[1e16, 1e16 + 2.0]);
        assert!(r.start < 0.951e16 && r.end > 1.049e16, "{r:?}");
        // A 10 ms window on a Unix-time axis is still resolved.
        let t = range(&[1.7e9, 1.7e9 + 0.01]);
        assert!(t.end - t.start < 0.02, "{t:?}");
        assert_eq!(range(&[0.0, 1e-250]), -1.0..1.0);
    }

    #[test]
    fn extreme_range_stays_finite() {
        let r = range(&[f64::MIN, f64::MAX]);
        assert_eq!(r, f64::MIN / 2.0..f64::MAX / 2.0);
        assert!((r.end - r.start).is_finite());
    }

    #[test]
    fn tick_labels_use_just_enough_digits() {
        let unit = -1.1..1.1;
        assert_eq!(tick_label(0.4, &unit, 0.2), "0.4");
        assert_eq!(tick_label(-1.0, &unit, 0.5), "-1.0");
        assert_eq!(tick_label(-1e-17, &unit, 0.2), "0.0");
        assert_eq!(tick_label(120.0, &(75.0..185.0), 20.0), "120");
        assert_eq!(tick_label(0.003, &(0.0..0.01), 0.001 - 1e-18), "0.003");
        assert_eq!(tick_label(1.5e6, &(1e6..2e6), 1e5), "1.5e6");
        assert_eq!(tick_label(1.4e7, &(8.7e6..1.53e7), 1e6), "1.4e7");
        assert_eq!(tick_label(1.4e7, &(8.7e6..1.53e7), 2e5), "1.40e7");
        assert_eq!(tick_label(-4e-4, &(-5e-4..5e-4), 2e-4), "-4e-4");
        assert_eq!(tick_label(0.0, &(-5e-4..5e-4), 2e-4), "0");
        assert_eq!(tick_label(1e300, &(0.0..2e300), 2e299), "1.0e300");
        assert_eq!(
            tick_label(1_700_000_000.004, &(1.7e9..1.7e9 + 0.01), 0.001),
            "1700000000.004"
        );
    }

    fn panel_with(x: &[f64], y: &[f64]) -> Corner {
        let panels = [Panel {
            title: "",
            x_label: "",
            y_label: "",
            series: vec![crate::Series { label: "s", x, y }],
        }];
        quietest_corner(&prepare(&panels)[0])
    }

    #[test]
    fn legend_avoids_data() {
        let x: Vec<f64> = (0..100).map(f64::from).collect();
        let rising: Vec<f64> = x.clone();
        let falling: Vec<f64> = x.iter().map(|v| -v).collect();
        assert_eq!(panel_with(&x, &rising), Corner::UpperLeft);
        assert_eq!(panel_with(&x, &falling), Corner::UpperRight);
        let flat = vec![1.0; 100];
        assert_eq!(panel_with(&x, &flat), Corner::UpperRight);
    }

    #[test]
    fn non_finite_points_split_runs() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0, f64::INFINITY];
        let y = [1.0, f64::NAN, 2.0, 3.0, f64::NAN, 5.0];
        assert_eq!(
            finite_runs(&x, &y),
            vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]
        );
        assert!(finite_runs(&[f64::NAN], &[1.0]).is_empty());
    }

    #[test]
    fn prepare_ignores_non_finite_values_in_ranges() {
        let x = [0.0, 10.0, f64::NAN];
        let y = [f64::NEG_INFINITY, 1.0, 1e300];
        let panels = [Panel {
            title: "t",
            x_label: "",
            y_label: "",
            series: vec![crate::Series {
                label: "s",
                x: &x,
                y: &y,
            }],
        }];
        let prepared = prepare(&panels);
        assert_eq!(prepared[0].x_range, 9.5..10.5);
        assert_eq!(prepared[0].y_range, 0.95..1.05);
    }

    #[test]
    fn decimation_bounds_points_and_keeps_peaks() {
        let n = 100_000;
        let mut points: Vec<Point> = (0..n)
            .map(|i| (i as f64, (i as f64 * 0.01).sin()))
            .collect();
        points[31_337].1 = 50.0;
        points[77_777].1 = -40.0;
        let x_range = -5000.0..105_000.0;
        let out = decimate(&points, &x_range, 800);
        assert!(out.len() <= 4 * 800, "{} points kept", out.len());
        assert!(out.contains(&points[31_337]) && out.contains(&points[77_777]));
        assert_eq!(out.first(), points.first());
        assert_eq!(out.last(), points.last());
        assert!(out.windows(2).all(|w| w[0].0 <= w[1].0), "order changed");
    }

    #[test]
    fn short_series_is_not_decimated() {
        let points = vec![(0.0, 1.0), (0.0, 2.0), (0.0, 3.0)];
        assert_eq!(decimate(&points, &(0.0..1.0), 1), points);
    }
}
