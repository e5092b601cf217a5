//! Line plots for ehsd simulation and log review, rendered to PNG and SVG in pure Rust.
//!
//! Text is drawn with an embedded DejaVu Sans font (licence in `assets/LICENSE-DejaVu.txt`),
//! so neither building nor running needs system font or image libraries.
//!
//! ```no_run
//! use ehs_plot::{Panel, Series, render};
//!
//! let t = [0.0, 0.001, 0.002];
//! let angle = [0.0, 0.5, 0.9];
//! let panels = [Panel {
//!     title: "Hip angle",
//!     x_label: "time [s]",
//!     y_label: "angle [deg]",
//!     series: vec![Series { label: "measured", x: &t, y: &angle }],
//! }];
//! // Writes out/run.png and out/run.svg.
//! render(&panels, std::path::Path::new("out/run"), (1200, 400))?;
//! # Ok::<(), ehs_plot::PlotError>(())
//! ```

mod data;
mod draw;
mod font;

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use plotters::prelude::{BitMapBackend, IntoDrawingArea, SVGBackend};

/// Largest accepted image side in pixels.
pub const MAX_SIDE_PX: u32 = 8192;

/// Smallest accepted image width in pixels.
pub const MIN_WIDTH_PX: u32 = 320;

/// Smallest accepted height of one panel in pixels.
pub const MIN_PANEL_HEIGHT_PX: u32 = 160;

/// One named line: `y[i]` plotted against `x[i]`.
///
/// Points with a non-finite coordinate are skipped and break the line.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend text; an empty label keeps the series out of the legend.
    pub label: &'a str,
    /// Abscissae; must have the same length as `y`.
    pub x: &'a [f64],
    /// Ordinates; must have the same length as `x`.
    pub y: &'a [f64],
}

/// One chart with shared axes for all of its series.
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    /// Caption above the chart.
    pub title: &'a str,
    /// Horizontal axis description.
    pub x_label: &'a str,
    /// Vertical axis description.
    pub y_label: &'a str,
    /// Lines drawn in this panel, each in its own colour.
    pub series: Vec<Series<'a>>,
}

/// Why a plot could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// `render` was given no panels.
    #[error("no panels to plot")]
    NoPanels,
    /// The image size is outside the accepted limits.
    #[error(
        "invalid plot size {width}x{height} for {panels} panel(s): width must be \
         {MIN_WIDTH_PX}..={MAX_SIDE_PX} px, height at most {MAX_SIDE_PX} px and at least \
         {MIN_PANEL_HEIGHT_PX} px per panel"
    )]
    InvalidSize {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// Number of panels to fit.
        panels: usize,
    },
    /// A series has different numbers of x and y values.
    #[error("series '{series}' in panel '{panel}' has {x_len} x values but {y_len} y values")]
    LengthMismatch {
        /// Title of the offending panel.
        panel: String,
        /// Label of the offending series.
        series: String,
        /// Length of `x`.
        x_len: usize,
        /// Length of `y`.
        y_len: usize,
    },
    /// The output stem has no file name to append extensions to.
    #[error("invalid plot output stem {}: it has no file name", .path.display())]
    InvalidStem {
        /// The stem as given.
        path: PathBuf,
    },
    /// The embedded font could not be parsed.
    #[error("embedded plot font could not be loaded")]
    Font,
    /// Drawing into the in-memory image failed.
    #[error("cannot draw plot {}: {message}", .path.display())]
    Draw {
        /// Output file the drawing was meant for.
        path: PathBuf,
        /// Drawing backend's description of the failure.
        message: String,
    },
    /// PNG encoding failed.
    #[error("cannot encode plot {}: {message}", .path.display())]
    Encode {
        /// Output file the image was meant for.
        path: PathBuf,
        /// Encoder's description of the failure.
        message: String,
    },
    /// Writing an output file failed.
    #[error("cannot write plot {}: {source}", .path.display())]
    Write {
        /// File that could not be written.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
}

/// Renders panels stacked vertically into `<stem>.png` and `<stem>.svg`.
///
/// Both files show the same content at `size_px` (width, height), each panel an equal share
/// of the height. Axis ranges cover the finite points of each panel with 5% padding; dense
/// series are reduced to min/max per pixel column for drawing. Existing files are overwritten;
/// the parent directory must exist.
///
/// # Errors
/// No panels, a size outside [`MIN_WIDTH_PX`]/[`MIN_PANEL_HEIGHT_PX`]..=[`MAX_SIDE_PX`], a
/// series with `x.len() != y.len()`, a stem without file name, or a failed write (the error
/// names the file).
pub fn render(panels: &[Panel<'_>], stem: &Path, size_px: (u32, u32)) -> Result<(), PlotError> {
    validate(panels, size_px)?;
    let png_path = with_appended_extension(stem, "png")?;
    let svg_path = with_appended_extension(stem, "svg")?;
    font::ensure_registered()?;

    let prepared = data::prepare(panels);
    let (width, height) = size_px;

    let mut svg = String::new();
    draw::draw(
        SVGBackend::with_string(&mut svg, size_px).into_drawing_area(),
        &prepared,
        draw::Stroke::Polyline,
    )
    .map_err(|e| PlotError::Draw {
        path: svg_path.clone(),
        message: e.to_string(),
    })?;

    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    draw::draw(
        BitMapBackend::with_buffer(&mut rgb, size_px).into_drawing_area(),
        &prepared,
        draw::Stroke::Segments,
    )
    .map_err(|e| PlotError::Draw {
        path: png_path.clone(),
        message: e.to_string(),
    })?;
    let png = encode_png(&rgb, size_px).map_err(|e| PlotError::Encode {
        path: png_path.clone(),
        message: e.to_string(),
    })?;

    write_file(&png_path, &png)?;
    write_file(&svg_path, svg.as_bytes())
}

fn validate(panels: &[Panel<'_>], (width, height): (u32, u32)) -> Result<(), PlotError> {
    if panels.is_empty() {
        return Err(PlotError::NoPanels);
    }
    let min_height = u64::from(MIN_PANEL_HEIGHT_PX) * panels.len() as u64;
    if !(MIN_WIDTH_PX..=MAX_SIDE_PX).contains(&width)
        || height > MAX_SIDE_PX
        || u64::from(height) < min_height
    {
        return Err(PlotError::InvalidSize {
            width,
            height,
            panels: panels.len(),
        });
    }
    for panel in panels {
        for series in &panel.series {
            if series.x.len() != series.y.len() {
                return Err(PlotError::LengthMismatch {
                    panel: panel.title.to_owned(),
                    series: series.label.to_owned(),
                    x_len: series.x.len(),
                    y_len: series.y.len(),
                });
            }
        }
    }
    Ok(())
}

/// `out/run.v2` + `png` → `out/run.v2.png` (unlike `Path::with_extension`).
fn with_appended_extension(stem: &Path, extension: &str) -> Result<PathBuf, PlotError> {
    let name = stem.file_name().ok_or_else(|| PlotError::InvalidStem {
        path: stem.to_path_buf(),
    })?;
    let mut file_name = OsString::from(name);
    file_name.push(".");
    file_name.push(extension);
    Ok(stem.with_file_name(file_name))
}

fn encode_png(rgb: &[u8], (width, height): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), PlotError> {
    std::fs::write(path, bytes).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn appended_extension_keeps_dots_in_stem() {
        let path = with_appended_extension(Path::new("out/run.v2"), "png");
        assert_eq!(path.ok(), Some(PathBuf::from("out/run.v2.png")));
    }

    #[test]
    fn stem_without_file_name_is_rejected() {
        assert!(matches!(
            with_appended_extension(Path::new(".."), "svg"),
            Err(PlotError::InvalidStem { .. })
        ));
    }

    #[test]
    fn size_limits_are_enforced() {
        let panels = [
            Panel {
                title: "a",
                x_label: "",
                y_label: "",
                series: vec![],
            },
            Panel {
                title: "b",
                x_label: "",
                y_label: "",
                series: vec![],
            },
        ];
        assert!(validate(&panels, (800, 2 * MIN_PANEL_HEIGHT_PX)).is_ok());
        for size in [
            (MIN_WIDTH_PX - 1, 600),
            (MAX_SIDE_PX + 1, 600),
            (800, 2 * MIN_PANEL_HEIGHT_PX - 1),
            (800, MAX_SIDE_PX + 1),
            (0, 0),
        ] {
            assert!(
                matches!(
                    validate(&panels, size),
                    Err(PlotError::InvalidSize { panels: 2, .. })
                ),
                "{size:?} accepted"
            );
        }
        assert!(matches!(
            validate(&[], (800, 600)),
            Err(PlotError::NoPanels)
        ));
    }
}
