//! Outputs of a study: one CSV per run, `metrics.json`, a text table, plots and an MCAP
//! recording of every run.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use ehs_mcap::{Options, Recorder, config_record, log_time_ns, run_metadata};
use ehs_plot::{Panel, Series, render};
use ehs_telemetry::{Telemetry, finite};
use serde::Serialize;

use crate::closed_loop::Sample;
use crate::metrics::Metrics;
use crate::study::RunRecord;

/// Plot size, px.
const PLOT_SIZE_PX: (u32, u32) = (1200, 1000);

/// One row of a run's CSV. Column names are those of ehsd's telemetry CSV for the same
/// quantities (`theta_meas_rad`, `pl_pa` measured, `current_a` applied), so that
/// `ehs-sim identify` reads both.
#[derive(Serialize)]
struct CsvRow {
    t_s: f64,
    ref_rad: f64,
    theta_true_rad: f64,
    theta_meas_rad: f64,
    theta_used_rad: f64,
    error_rad: f64,
    current_a: f64,
    pl_pa: f64,
    pl_true_pa: f64,
    disturbance_nm: f64,
    dead_time_est_s: f64,
    flow_gain_est: f64,
    supply_pressure_est_pa: f64,
    inertia_est_kg_m2: f64,
    damping_est_nm_s_rad: f64,
    gravity_torque_est_nm: f64,
    external_torque_est_nm: f64,
}

/// Writes one run's periods as CSV (columns of [`CsvRow`]: times s, angles rad, current
/// A, pressures Pa, torque N m).
pub fn write_csv(path: &Path, run: &RunRecord) -> Result<()> {
    let mut w = csv::Writer::from_path(path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    for s in &run.samples {
        w.serialize(CsvRow {
            t_s: s.t_s,
            ref_rad: s.ref_rad,
            theta_true_rad: s.theta_true_rad,
            theta_meas_rad: s.theta_meas_rad,
            theta_used_rad: s.theta_used_rad,
            error_rad: s.theta_true_rad - s.ref_rad,
            current_a: s.current_a,
            pl_pa: s.pl_meas_pa,
            pl_true_pa: s.pl_true_pa,
            disturbance_nm: s.disturbance_nm,
            dead_time_est_s: s.estimates.dead_time_s,
            flow_gain_est: s.estimates.flow_gain_ratio,
            supply_pressure_est_pa: s.estimates.supply_pa,
            inertia_est_kg_m2: s.estimates.inertia_kg_m2,
            damping_est_nm_s_rad: s.estimates.damping_nm_s_rad,
            gravity_torque_est_nm: s.estimates.gravity_torque_nm,
            external_torque_est_nm: s.estimates.external_torque_nm,
        })
        .with_context(|| format!("cannot write {}", path.display()))?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))
}

/// One period of a run as ehsd's telemetry (no safety state or timing offline; the
/// estimates as the daemon's, from the one table of fields).
fn telemetry(cycle: u64, s: &Sample) -> Telemetry {
    let mut t = Telemetry {
        cycle,
        t_s: s.t_s,
        ref_rad: finite(s.ref_rad),
        theta_meas_rad: finite(s.theta_meas_rad),
        theta_true_rad: finite(s.theta_true_rad),
        theta_used_rad: finite(s.theta_used_rad),
        error_rad: finite(s.theta_true_rad - s.ref_rad),
        error_used_rad: finite(s.theta_used_rad - s.ref_rad),
        current_a: finite(s.current_a),
        pl_pa: finite(s.pl_meas_pa),
        pl_true_pa: finite(s.pl_true_pa),
        disturbance_nm: finite(s.disturbance_nm),
        ..Telemetry::default()
    };
    t.set_estimates(&s.estimates);
    t
}

/// Writes every run to one MCAP file: `/<label>/telemetry` per run (every period, ehsd's
/// telemetry schema), a `metrics` metadata record per run, a `run` record (the
/// `command`), and each of `files` (the configuration, the plant file) attached.
pub fn write_mcap(path: &Path, runs: &[RunRecord], files: &[&Path], command: &str) -> Result<()> {
    let context = || format!("cannot write {}", path.display());
    let mut r = Recorder::create(path, Options::default()).with_context(context)?;
    let extra = [("command".to_owned(), command.to_owned())];
    r.metadata(
        "run",
        run_metadata("ehs-sim", env!("CARGO_PKG_VERSION"), extra),
    )
    .with_context(context)?;
    for file in files {
        let content =
            std::fs::read(file).with_context(|| format!("cannot read {}", file.display()))?;
        config_record(&mut r, &file.display().to_string(), &content, 0, "start")
            .with_context(context)?;
    }
    for run in runs {
        let prefix = format!("/{}", run.label());
        let channel = r
            .channel::<Telemetry>(&format!("{prefix}/telemetry"))
            .with_context(context)?;
        for (cycle, s) in (0u64..).zip(&run.samples) {
            r.write(&channel, log_time_ns(s.t_s), &telemetry(cycle, s))
                .with_context(context)?;
        }
        let mut entries = vec![
            ("topic_prefix".to_owned(), prefix),
            ("controller".to_owned(), run.controller.name().to_owned()),
            ("trajectory".to_owned(), run.trajectory.clone()),
            ("delay_s".to_owned(), run.delay_s.to_string()),
        ];
        if let serde_json::Value::Object(m) = serde_json::to_value(&run.metrics)? {
            entries.extend(m.into_iter().map(|(k, v)| (k, v.to_string())));
        }
        r.metadata("metrics", entries.into_iter().collect())
            .with_context(context)?;
    }
    r.finish().with_context(context)
}

#[derive(Serialize)]
struct JsonRun<'a> {
    controller: &'a str,
    trajectory: &'a str,
    delay_s: f64,
    #[serde(flatten)]
    metrics: &'a Metrics,
}

#[derive(Serialize)]
struct JsonRuns<'a> {
    runs: Vec<JsonRun<'a>>,
}

/// The `metrics.json` document: `{"runs":[{controller, trajectory, delay_s, ...metrics}]}`.
pub fn metrics_json(runs: &[RunRecord]) -> String {
    let doc = JsonRuns {
        runs: runs
            .iter()
            .map(|r| JsonRun {
                controller: r.controller.name(),
                trajectory: &r.trajectory,
                delay_s: r.delay_s,
                metrics: &r.metrics,
            })
            .collect(),
    };
    serde_json::to_string_pretty(&doc).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "-".into(), |v| format!("{v:.digits$}"))
}

/// A fixed-width table of the runs' metrics.
pub fn table(runs: &[RunRecord]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<8} {:<10} {:>7} {:>10} {:>10} {:>9} {:>8} {:>7} {:>8} {:>9} {:>9} {:>6}",
        "ctrl",
        "trajectory",
        "delay_s",
        "rmse_deg",
        "max_deg",
        "ss_deg",
        "over_%",
        "rise_s",
        "settle_s",
        "tv_a",
        "max_i_a",
        "stable"
    );
    for r in runs {
        let m = &r.metrics;
        let _ = writeln!(
            out,
            "{:<8} {:<10} {:>7.3} {:>10} {:>10} {:>9} {:>8} {:>7} {:>8} {:>9.4} {:>9.5} {:>6}",
            r.controller.name(),
            r.trajectory,
            r.delay_s,
            opt(m.rmse_deg, 4),
            opt(m.max_abs_err_deg, 4),
            opt(m.steady_state_err_deg, 4),
            opt(m.overshoot_pct, 2),
            opt(m.rise_time_s, 3),
            opt(m.settling_time_s, 3),
            m.control_tv,
            m.max_abs_current_a,
            if m.stable { "yes" } else { "NO" }
        );
    }
    out
}

/// Columns of a group of runs, owned so that the plot can borrow them.
struct Columns {
    label: String,
    t: Vec<f64>,
    theta_deg: Vec<f64>,
    err_deg: Vec<f64>,
    current_ma: Vec<f64>,
}

fn columns(run: &RunRecord, label: String) -> Columns {
    Columns {
        label,
        t: run.samples.iter().map(|s| s.t_s).collect(),
        theta_deg: run
            .samples
            .iter()
            .map(|s| s.theta_true_rad.to_degrees())
            .collect(),
        err_deg: run
            .samples
            .iter()
            .map(|s| (s.theta_true_rad - s.ref_rad).to_degrees())
            .collect(),
        current_ma: run.samples.iter().map(|s| s.current_a * 1e3).collect(),
    }
}

/// Which panels a figure shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    /// Angle vs reference, tracking error and current.
    All,
    /// Angle vs reference only.
    Angle,
    /// Tracking error only.
    Error,
    /// Current only.
    Current,
}

/// Plots `runs` (one line each, labelled by `label_of`) against the first run's
/// reference into `<stem>.png` and `<stem>.svg`.
pub fn plot(
    runs: &[&RunRecord],
    title: &str,
    figure: Figure,
    label_of: impl Fn(&RunRecord) -> String,
    stem: &Path,
) -> Result<()> {
    let Some(first) = runs.first() else {
        return Ok(());
    };
    let cols: Vec<Columns> = runs.iter().map(|r| columns(r, label_of(r))).collect();
    let t_ref: Vec<f64> = first.samples.iter().map(|s| s.t_s).collect();
    let ref_deg: Vec<f64> = first
        .samples
        .iter()
        .map(|s| s.ref_rad.to_degrees())
        .collect();

    let angle_title = format!("{title}: joint angle");
    // The reference goes last so that each run keeps the same colour in every panel.
    let mut angle: Vec<Series<'_>> = cols
        .iter()
        .map(|c| Series {
            label: &c.label,
            x: &c.t,
            y: &c.theta_deg,
        })
        .collect();
    angle.push(Series {
        label: "reference",
        x: &t_ref,
        y: &ref_deg,
    });
    let error_title = format!("{title}: tracking error (true angle - reference)");
    let error = cols
        .iter()
        .map(|c| Series {
            label: &c.label,
            x: &c.t,
            y: &c.err_deg,
        })
        .collect();
    let current_title = format!("{title}: valve current command");
    let current = cols
        .iter()
        .map(|c| Series {
            label: &c.label,
            x: &c.t,
            y: &c.current_ma,
        })
        .collect();
    let panel = |title, y_label, series| Panel {
        title,
        x_label: "time [s]",
        y_label,
        series,
    };
    let a = panel(&angle_title, "angle [deg]", angle);
    let e = panel(&error_title, "error [deg]", error);
    let c = panel(&current_title, "current [mA]", current);
    let (panels, size) = match figure {
        Figure::All => (vec![a, e, c], PLOT_SIZE_PX),
        Figure::Angle => (vec![a], (1200, 500)),
        Figure::Error => (vec![e], (1200, 500)),
        Figure::Current => (vec![c], (1200, 500)),
    };
    render(&panels, stem, size).with_context(|| format!("cannot plot {}", stem.display()))
}
