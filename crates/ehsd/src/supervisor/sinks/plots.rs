//! Plots of a run (`ehsd --plots DIR`): angle against reference, tracking error, valve
//! current and wake-up latency over time, from a bounded history the supervisor keeps
//! (when it fills, every other point is dropped and the stride doubles, so a run of any
//! length plots in bounded memory), rendered when the run ends.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_plot::{Panel, Series, render};
use tracing::info;

use super::Sink;
use ehs_loop::telemetry::{CycleRecord, StateCode};

/// The plots sink: the history of the run, plotted into `DIR/ehsd-run.{png,svg}` at its
/// end; with several joints, one panel set per joint, titled with its name, into
/// `DIR/ehsd-run-NAME.{png,svg}`.
pub struct Plots {
    /// Each joint's name and history, in configuration order.
    joints: Vec<(String, History)>,
    dir: PathBuf,
}

impl Plots {
    /// Plots the joints named `joints` into `dir` (created at the end if need be).
    pub fn new(dir: &Path, joints: Vec<String>) -> Self {
        Self {
            joints: joints
                .into_iter()
                .map(|name| (name, History::new()))
                .collect(),
            dir: dir.to_path_buf(),
        }
    }
}

impl Sink for Plots {
    fn name(&self) -> &'static str {
        "plots"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        if let Some((_, history)) = self.joints.get_mut(usize::from(record.joint)) {
            history.push(record);
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        let several = self.joints.len() > 1;
        for (name, history) in &self.joints {
            let png = if several {
                history.render(&self.dir, &format!("ehsd-run-{name}"), Some(name))?
            } else {
                history.render(&self.dir, "ehsd-run", None)?
            };
            info!(path = %png.display(), "plots written");
        }
        Ok(())
    }
}

/// Most points kept per series.
const CAPACITY: usize = 20_000;

/// Plot size, px.
const SIZE_PX: (u32, u32) = (1200, 1300);

/// The decimated history of a run.
#[derive(Debug, Default)]
pub struct History {
    stride: u64,
    seen: u64,
    t_s: Vec<f64>,
    ref_deg: Vec<f64>,
    true_deg: Vec<f64>,
    measured_deg: Vec<f64>,
    error_deg: Vec<f64>,
    current_ma: Vec<f64>,
    latency_us: Vec<f64>,
}

impl History {
    /// An empty history.
    pub fn new() -> Self {
        Self {
            stride: 1,
            ..Self::default()
        }
    }

    /// Points kept.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// No points kept.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Adds one period's record (kept if it falls on the current stride).
    pub fn push(&mut self, r: &CycleRecord) {
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.stride) {
            return;
        }
        if self.t_s.len() == CAPACITY {
            self.halve();
            if !(self.seen - 1).is_multiple_of(self.stride) {
                return;
            }
        }
        let driving = r.ref_rad.is_finite() && r.state.drives_valve();
        let reference = if driving { r.ref_rad } else { f64::NAN };
        self.t_s.push(r.t_s);
        self.ref_deg.push(reference.to_degrees());
        self.true_deg.push(r.theta_true_rad.to_degrees());
        self.measured_deg.push(r.theta_meas_rad.to_degrees());
        // The error of the control law, not of the category-1 ramp at the stop.
        let tracking = matches!(r.state, StateCode::Running | StateCode::Holding);
        let error = if tracking {
            r.theta_true_rad - reference
        } else {
            f64::NAN
        };
        self.error_deg.push(error.to_degrees());
        self.current_ma.push(r.current_a * 1e3);
        self.latency_us.push(r.latency_s * 1e6);
    }

    fn halve(&mut self) {
        for v in [
            &mut self.t_s,
            &mut self.ref_deg,
            &mut self.true_deg,
            &mut self.measured_deg,
            &mut self.error_deg,
            &mut self.current_ma,
            &mut self.latency_us,
        ] {
            let mut i = 0;
            v.retain(|_| {
                i += 1;
                (i - 1) % 2 == 0
            });
        }
        self.stride *= 2;
    }

    /// Writes `DIR/STEM.png` and `.svg`, the panels titled with `joint`'s name if given;
    /// returns the PNG's path.
    pub fn render(&self, dir: &Path, stem: &str, joint: Option<&str>) -> Result<PathBuf> {
        let titles: Vec<String> = [
            "joint angle",
            "tracking error (true - reference)",
            "valve current command",
            "control thread wake-up latency",
        ]
        .iter()
        .map(|t| joint.map_or_else(|| (*t).to_owned(), |j| format!("{j}: {t}")))
        .collect();
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let mut angle = vec![
            Series {
                label: "reference",
                x: &self.t_s,
                y: &self.ref_deg,
            },
            Series {
                label: "measured (delayed)",
                x: &self.t_s,
                y: &self.measured_deg,
            },
        ];
        let has_truth = self.true_deg.iter().any(|v| v.is_finite());
        if has_truth {
            angle.insert(
                1,
                Series {
                    label: "true angle",
                    x: &self.t_s,
                    y: &self.true_deg,
                },
            );
        }
        let panel = |title, y_label, series| Panel {
            title,
            x_label: "time [s]",
            y_label,
            series,
        };
        let mut panels = vec![panel(&titles[0], "angle [deg]", angle)];
        if has_truth {
            panels.push(panel(
                &titles[1],
                "error [deg]",
                vec![Series {
                    label: "",
                    x: &self.t_s,
                    y: &self.error_deg,
                }],
            ));
        }
        panels.push(panel(
            &titles[2],
            "current [mA]",
            vec![Series {
                label: "",
                x: &self.t_s,
                y: &self.current_ma,
            }],
        ));
        panels.push(panel(
            &titles[3],
            "latency [us]",
            vec![Series {
                label: "",
                x: &self.t_s,
                y: &self.latency_us,
            }],
        ));
        let stem = dir.join(stem);
        render(&panels, &stem, SIZE_PX).context("cannot plot the run")?;
        Ok(stem.with_extension("png"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(i: u64) -> CycleRecord {
        CycleRecord {
            cycle: i,
            t_s: i as f64 * 1e-3,
            state: StateCode::Running,
            ref_rad: 0.1,
            theta_true_rad: 0.1,
            ..CycleRecord::default()
        }
    }

    #[test]
    fn history_stays_bounded_and_spans_the_whole_run() {
        let mut h = History::new();
        let n = 5 * CAPACITY as u64 + 7;
        for i in 0..n {
            h.push(&record(i));
        }
        assert!(h.len() <= CAPACITY && h.len() > CAPACITY / 4, "{}", h.len());
        assert_eq!(h.t_s[0], 0.0);
        assert!(h.t_s.last().unwrap() * 1e3 > (n - 2 * h.stride) as f64);
        assert!(h.t_s.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn a_run_renders_to_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let mut h = History::new();
        for i in 0..2000 {
            h.push(&record(i));
        }
        let png = h.render(dir.path(), "ehsd-run", None).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        assert!(dir.path().join("ehsd-run.svg").exists());
    }
}
