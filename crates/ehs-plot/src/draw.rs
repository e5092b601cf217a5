//! Backend-independent drawing of prepared panels.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::data::{Corner, PreparedPanel, decimate, quietest_corner, tick_label};
use crate::font::FAMILY;

/// Tableau 10: distinct, colour-blind-friendly hues for the first series of a panel.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Colour of the `index`-th series in a panel; past the palette it continues with Palette99.
fn series_color(index: usize) -> RGBColor {
    match PALETTE.get(index) {
        Some(&c) => c,
        None => {
            let (r, g, b) = Palette99::pick(index - PALETTE.len()).rgb();
            RGBColor(r, g, b)
        }
    }
}

/// How lines reach the backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stroke {
    /// One polyline per run; the viewer joins segments (SVG).
    Polyline,
    /// One element per segment. plotters' raster polyline joins for strokes wider than 1 px
    /// grow long spikes at the acute angles dense data has, separate segments do not.
    Segments,
}

/// Sizes in pixels derived from the panel size so text stays readable.
struct Metrics {
    title: f64,
    axis_desc: f64,
    tick: f64,
    legend: f64,
    margin: u32,
    gap: u32,
    line_width: u32,
    legend_line: u32,
}

impl Metrics {
    fn new(width: u32, panel_height: u32) -> Self {
        let scale = (f64::from(width) / 1000.0)
            .min(f64::from(panel_height) / 300.0)
            .clamp(0.8, 3.0);
        let px = |v: f64| (v * scale).round() as u32;
        Self {
            title: 22.0 * scale,
            axis_desc: 17.0 * scale,
            tick: 15.0 * scale,
            legend: 15.0 * scale,
            margin: px(12.0),
            gap: px(8.0),
            line_width: px(2.0).max(1),
            legend_line: px(24.0),
        }
    }
}

/// Draws `panels` stacked vertically on `root` and presents the result.
pub(crate) fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[PreparedPanel<'_>],
    stroke: Stroke,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (panel, area) in panels.iter().zip(&areas) {
        let (width, height) = area.dim_in_pixel();
        draw_panel(area, panel, &Metrics::new(width, height), stroke)?;
    }
    root.present()
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &PreparedPanel<'_>,
    m: &Metrics,
    stroke: Stroke,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let tick_font = TextStyle::from((FAMILY, m.tick).into_font());
    let desc_font = TextStyle::from((FAMILY, m.axis_desc).into_font());
    let (_, tick_height) = area.estimate_text_size("0", &tick_font)?;
    let (_, desc_height) = area.estimate_text_size("0", &desc_font)?;
    let (x, y) = (&panel.x_range, &panel.y_range);
    // Measured at the smallest step (most digits): an upper bound for the final labels.
    let x_tick_width = widest_tick(area, x, tick_step(x, MAX_TICKS), &tick_font)?;
    let y_tick_width = widest_tick(area, y, tick_step(y, MAX_TICKS), &tick_font)?;

    let mut builder = ChartBuilder::on(area);
    builder
        .margin(m.margin)
        .x_label_area_size(tick_height + desc_height + 3 * m.gap)
        .y_label_area_size(y_tick_width + desc_height + 3 * m.gap);
    if !panel.title.is_empty() {
        builder.caption(panel.title, (FAMILY, m.title));
    }
    let mut chart = builder.build_cartesian_2d(x.clone(), y.clone())?;

    let (plot_width, plot_height) = chart.plotting_area().dim_in_pixel();
    // Leave at least two label widths per x tick and two label heights per y tick.
    let x_ticks = tick_count(plot_width, 2 * x_tick_width);
    let y_ticks = tick_count(plot_height, 2 * tick_height);
    let (x_step, y_step) = (tick_step(x, x_ticks), tick_step(y, y_ticks));
    let x_fmt = |v: &f64| tick_label(*v, x, x_step);
    let y_fmt = |v: &f64| tick_label(*v, y, y_step);
    chart
        .configure_mesh()
        .x_desc(panel.x_label)
        .y_desc(panel.y_label)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_labels(x_ticks)
        .y_labels(y_ticks)
        .max_light_lines(4)
        .label_style(tick_font)
        .axis_desc_style(desc_font)
        .bold_line_style(RGBColor(200, 200, 200))
        .light_line_style(RGBColor(236, 236, 236))
        .axis_style(BLACK)
        .draw()?;

    let mut any_label = false;
    for (index, series) in panel.series.iter().enumerate() {
        let color = series_color(index);
        let line = color.stroke_width(m.line_width);
        let mut legend_pending = !series.label.is_empty();
        any_label |= legend_pending;
        // A series with no finite point still gets its legend entry from an empty line.
        let empty_run = Vec::new();
        let runs = if series.runs.is_empty() {
            std::slice::from_ref(&empty_run)
        } else {
            series.runs.as_slice()
        };
        for run in runs {
            let annotation = if let [single] = run.as_slice() {
                // A lone point would be an invisible zero-length line.
                chart.draw_series(std::iter::once(Circle::new(
                    *single,
                    m.line_width + 1,
                    color.filled(),
                )))?
            } else {
                let points = decimate(run, x, plot_width);
                match stroke {
                    Stroke::Polyline => chart.draw_series(LineSeries::new(points, line))?,
                    Stroke::Segments => chart.draw_series(
                        points
                            .windows(2)
                            .map(|w| PathElement::new([w[0], w[1]], line)),
                    )?,
                }
            };
            if legend_pending {
                let len = m.legend_line as i32;
                annotation
                    .label(series.label)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + len, y)], line));
                legend_pending = false;
            }
        }
    }

    if any_label {
        let position = match quietest_corner(panel) {
            Corner::UpperRight => SeriesLabelPosition::UpperRight,
            Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
            Corner::LowerRight => SeriesLabelPosition::LowerRight,
            Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
        };
        chart
            .configure_series_labels()
            .position(position)
            .margin(m.gap)
            .legend_area_size(m.legend_line + m.gap)
            .label_font((FAMILY, m.legend))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()?;
    }
    Ok(())
}

/// Width in pixels of the widest tick label on an axis spanning `range` with ticks `step`
/// apart. Labels share one format per axis, so the ends and the middle bound it.
fn widest_tick<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    range: &Range<f64>,
    step: f64,
    font: &TextStyle<'_>,
) -> Result<u32, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut widest = 0;
    for v in [range.start, range.end, range.start / 2.0 + range.end / 2.0] {
        widest = widest.max(
            area.estimate_text_size(&tick_label(v, range, step), font)?
                .0,
        );
    }
    Ok(widest)
}

/// Distance between the ticks plotters places on `range` when asked for at most `ticks`.
fn tick_step(range: &Range<f64>, ticks: usize) -> f64 {
    match RangedCoordf64::from(range.clone()).key_points(ticks)[..] {
        [first, second, ..] => second - first,
        _ => range.end - range.start,
    }
}

/// Most ticks plotters may place on one axis.
const MAX_TICKS: usize = 10;

/// Number of ticks (3..=[`MAX_TICKS`]) that fit `length` pixels at `spacing` pixels each.
/// plotters may place fewer to land on round values.
fn tick_count(length: u32, spacing: u32) -> usize {
    (length / spacing.max(1)).clamp(3, MAX_TICKS as u32) as usize
}
