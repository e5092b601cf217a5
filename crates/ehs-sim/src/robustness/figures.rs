//! The robustness figures: error traces of representative cases (the paper's SMC-SP,
//! the robust one, PID-SP), and the bandwidth trade-off.

use std::path::Path;

use anyhow::{Context, Result};
use ehs_plot::{Panel, Series, render};

use super::scenario::Outcome;
use super::tradeoff::Point;
use crate::study::RunRecord;

/// A labelled error trace: (label, time s, error deg).
type Trace = (String, Vec<f64>, Vec<f64>);

fn error_deg(r: &RunRecord) -> (Vec<f64>, Vec<f64>) {
    r.samples
        .iter()
        .map(|s| (s.t_s, (s.theta_true_rad - s.ref_rad).to_degrees()))
        .unzip()
}

/// One panel per case: the tracking error of each controller.
pub fn cases(cases: &[(&str, &Outcome)], stem: &Path) -> Result<()> {
    let traces: Vec<Vec<Trace>> = cases
        .iter()
        .map(|(_, o)| {
            let mut t = Vec::new();
            if let Some(p) = &o.paper {
                let (x, y) = error_deg(p);
                t.push(("paper's SMC-SP".to_owned(), x, y));
            }
            for (name, r) in [("robust SMC-SP", &o.robust), ("PID-SP", &o.pid)] {
                let (x, y) = error_deg(r);
                t.push((name.to_owned(), x, y));
            }
            t
        })
        .collect();
    let titles: Vec<String> = cases
        .iter()
        .map(|(name, _)| format!("{name}: tracking error"))
        .collect();
    let panels: Vec<Panel<'_>> = traces
        .iter()
        .zip(&titles)
        .map(|(t, title)| Panel {
            title,
            x_label: "time [s]",
            y_label: "error [deg]",
            series: t
                .iter()
                .map(|(label, x, y)| Series { label, x, y })
                .collect(),
        })
        .collect();
    let height = 320 * u32::try_from(panels.len()).unwrap_or(1);
    render(&panels, stem, (1200, height)).with_context(|| format!("cannot plot {}", stem.display()))
}

/// The trade-off against the correction's bandwidth.
pub fn tradeoff(points: &[Point], stem: &Path) -> Result<()> {
    let x: Vec<f64> = points.iter().map(|p| p.correction_hz).collect();
    let col = |f: fn(&Point) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    let (tv, push, gait, noise) = (
        col(|p| p.noise_tv_ratio),
        col(|p| p.push_rmse_deg),
        col(|p| p.combined_gait_rmse_deg),
        col(|p| p.noise_rmse_deg),
    );
    let panels = vec![
        Panel {
            title: "angle noise 1e-3 rad: valve current's total variation against the noise-free run",
            x_label: "correction_hz [Hz]",
            y_label: "TV ratio",
            series: vec![Series {
                label: "noise 1e-3 rad",
                x: &x,
                y: &tv,
            }],
        },
        Panel {
            title: "RMS tracking error",
            x_label: "correction_hz [Hz]",
            y_label: "RMS [deg]",
            series: vec![
                Series {
                    label: "20 N m push",
                    x: &x,
                    y: &push,
                },
                Series {
                    label: "combined mismatch, gait",
                    x: &x,
                    y: &gait,
                },
                Series {
                    label: "noise 1e-3 rad",
                    x: &x,
                    y: &noise,
                },
            ],
        },
    ];
    render(&panels, stem, (1200, 800)).with_context(|| format!("cannot plot {}", stem.display()))
}
