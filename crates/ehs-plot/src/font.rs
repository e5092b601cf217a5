//! Registration of the embedded font with plotters' font table.

use std::sync::OnceLock;

use plotters::style::{FontStyle, register_font};

use crate::PlotError;

/// Family name all plot text is drawn with; SVG viewers resolve it to their own sans font.
pub(crate) const FAMILY: &str = "sans-serif";

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

static REGISTERED: OnceLock<bool> = OnceLock::new();

/// Registers DejaVu Sans as [`FAMILY`] on first use; later calls only report the outcome.
pub(crate) fn ensure_registered() -> Result<(), PlotError> {
    let ok =
        *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok());
    if ok { Ok(()) } else { Err(PlotError::Font) }
}
