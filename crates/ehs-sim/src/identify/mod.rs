//! `ehs-sim identify`: the dead time and the model's identifiable parameter groups from
//! a rig's log, by batch least squares on the mechanical and the load-pressure
//! equations; a fit report with intervals and a replay; a config with the identified
//! `[plant]` (`docs/identification.md`).

pub mod bounds;
pub mod config_out;
pub mod dead_time;
pub mod estimate;
pub mod fit_report;
mod joints;
pub mod log;
pub mod lsq;
pub mod mechanics;
pub mod pressure;
pub mod progress;
pub mod replay_fit;
pub mod update;

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use ehs_config::Config;

use bounds::Bounds;
use dead_time::{PressureResult, ScanRange};
use fit_report::Report;
use log::Log;
use mechanics::MechanicsResult;
use progress::Progress;

/// Fewest equations each of the two regressions needs (2 s at 1 kHz).
pub const MIN_EQUATIONS: usize = 2000;
/// Smallest upper end of the dead-time scan, s.
const MIN_SCAN_MAX_S: f64 = 0.2;
/// Most whole-period dead times scanned (each candidate costs a pass over the log; 0.2 s
/// at the shortest period read, 0.1 ms).
pub const MAX_SCAN_CANDIDATES: usize = 2001;

/// Command-line arguments of `identify`.
#[derive(Args, Debug)]
pub struct IdentifyArgs {
    /// The log: ehs-sim's per-run CSV (`compare --out`) or ehsd's telemetry CSV.
    #[arg(long)]
    pub input: PathBuf,
    /// The config to start from; every section but the identified [plant] keys is kept
    /// (default: the built-in nominal set).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The identified config to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Smallest dead time scanned, s (default 0; in closed loop a candidate shorter than
    /// the 10 ms load-pressure window fits currents that reacted to the noise of the
    /// measurements it is fitted to: docs/identification.md).
    #[arg(long)]
    pub dead_time_min_s: Option<f64>,
    /// Largest dead time scanned, s (default: twice the config's, at least 0.2 s).
    #[arg(long)]
    pub dead_time_max_s: Option<f64>,
    /// Write the identified config even if it replays the log worse than the input
    /// config (by default that is an error and nothing is written).
    #[arg(long)]
    pub accept_worse: bool,
    /// The joint whose rows of an ehsd telemetry CSV of several joints are read (its
    /// `joint` column). The model started from, and written with the identified keys,
    /// is --config's top-level `[plant]`.
    #[arg(long, value_name = "NAME")]
    pub joint: Option<String>,
}

/// The whole-sample dead times to scan.
fn scan_range(args: &IdentifyArgs, config: &Config, period_s: f64) -> Result<ScanRange> {
    let seconds = |arg: Option<f64>, name: &str, default: f64| match arg {
        Some(s) if s.is_finite() && (0.0..=1.0).contains(&s) => Ok(s),
        Some(s) => bail!("--{name}: {s} s must be in [0, 1]"),
        None => Ok(default),
    };
    let min_s = seconds(args.dead_time_min_s, "dead-time-min-s", 0.0)?;
    let max_s = seconds(
        args.dead_time_max_s,
        "dead-time-max-s",
        (2.0 * config.plant.dead_time_s).max(MIN_SCAN_MAX_S),
    )?;
    let range = ScanRange {
        n_min: (min_s / period_s).round() as usize,
        n_max: (max_s / period_s).round() as usize,
    };
    if range.n_max < range.n_min + 2 {
        bail!("the dead-time scan {min_s} s .. {max_s} s must span at least two periods");
    }
    if range.candidates() > MAX_SCAN_CANDIDATES {
        bail!(
            "the dead-time scan {min_s} s .. {max_s} s is {} periods of {} ms, more than the \
             {MAX_SCAN_CANDIDATES} scanned (narrow it with --dead-time-min-s, --dead-time-max-s)",
            range.candidates(),
            period_s * 1e3
        );
    }
    Ok(range)
}

/// Reads the log within the config's bounds and checks it is long enough for `range`.
fn read_log(args: &IdentifyArgs, config: &Config, progress: &Progress) -> Result<(Log, ScanRange)> {
    progress.phase(&format!(
        "reading {} (every value checked against the config's bounds)",
        args.input.display()
    ));
    let log = log::read(&args.input, &Bounds::of(config), args.joint.as_deref())?;
    let range = scan_range(args, config, log.period_s)?;
    let period_s = config.controller.period_s;
    if (log.period_s / period_s - 1.0).abs() > 0.01 {
        eprintln!(
            "ehs-sim identify: warning: the log's period {} ms is not the config's control \
             period {} ms; the dead time is written in whole periods of the config's",
            log.period_s * 1e3,
            period_s * 1e3
        );
    }
    progress.phase(&format!(
        "{}: {} periods of {} ms in {} segments",
        args.input.display(),
        log.samples(),
        log.period_s * 1e3,
        log.segments.len()
    ));
    let history = range.n_max + 2 + (dead_time::WINDOW_S / log.period_s).round() as usize;
    let usable: usize = log
        .segments
        .iter()
        .map(|s| s.len().saturating_sub(history))
        .sum();
    if usable < MIN_EQUATIONS {
        bail!(
            "{}: too few samples: {usable} periods beyond the largest dead time scanned ({} s) \
             and a window in segments without gaps (need {MIN_EQUATIONS})",
            args.input.display(),
            range.n_max as f64 * log.period_s
        );
    }
    Ok((log, range))
}

/// Fits the mechanical and the load-pressure equation.
fn fit(
    args: &IdentifyArgs,
    config: &Config,
    log: &Log,
    range: ScanRange,
    progress: &Progress,
) -> Result<(MechanicsResult, PressureResult)> {
    let plant = &config.plant;
    let nominal = mechanics::Nominal {
        a1r_m3_rad: plant.derived().a1r,
        j_kg_m2: plant.J,
        b_nm_s_rad: plant.B,
        gravity_torque_nm: plant.gravity_torque,
    };
    progress.phase("mechanics: fitting A1R/J, B/J, g/J and T_ext/J (at most four fits)");
    let unsolved = |what: &str| {
        format!(
            "{}: the {what} equation's least squares found no solution (its numbers are not \
             finite or its SVD did not converge in {} sweeps)",
            args.input.display(),
            lsq::MAX_SVD_ITERATIONS
        )
    };
    let Some(mech) = mechanics::identify(log, &nominal) else {
        bail!(unsolved("mechanical"));
    };
    let Some(press) = dead_time::identify(log, plant, range, progress) else {
        bail!(unsolved("load-pressure"));
    };
    if mech.fit.samples < MIN_EQUATIONS || press.fit.samples < MIN_EQUATIONS {
        bail!(
            "{}: too few samples: {} mechanical and {} load-pressure equations (need {})",
            args.input.display(),
            mech.fit.samples,
            press.fit.samples,
            MIN_EQUATIONS
        );
    }
    Ok((mech, press))
}

/// Refuses a model that replays the log worse than the input config's, unless
/// `--accept-worse`.
fn check_replay(args: &IdentifyArgs, report: &Report) -> Result<()> {
    let Some((identified, nominal)) = report.worse_than_nominal() else {
        return Ok(());
    };
    let figures = format!(
        "the identified model replays the log worse than the nominal one: angle RMS {:.4} deg \
         against {:.4} deg",
        identified.to_degrees(),
        nominal.to_degrees()
    );
    if !args.accept_worse {
        bail!(
            "{}: {figures}; no config written (--accept-worse writes it anyway)",
            args.input.display()
        );
    }
    eprintln!("ehs-sim identify: warning: {figures}; written as --accept-worse asks");
    Ok(())
}

/// Runs `identify`: reads the log, fits, prints the report, writes the config.
pub fn run(args: &IdentifyArgs) -> Result<()> {
    let progress = Progress::stderr();
    let config = crate::load_config(args.config.as_deref())?;
    let (log, range) = read_log(args, &config, &progress)?;
    let (mech, press) = fit(args, &config, &log, range, &progress)?;
    let plant = &config.plant;
    let update = update::apply(plant, &mech, &press, config.controller.period_s);
    progress.phase(&format!(
        "replay: the nominal and the identified model, open loop over {} s windows",
        replay_fit::WINDOW_S
    ));
    let report = Report::new(&log, &config, &mech, &press, &update, range);
    print!("{report}");
    for w in report.warnings() {
        eprintln!("ehs-sim identify: warning: {w}");
    }
    if update.changes.is_empty() {
        bail!(
            "{}: nothing is excited enough to identify; no config written (record an \
             excitation run: docs/identification.md)",
            args.input.display()
        );
    }
    check_replay(args, &report)?;
    let base = config_out::base_text(args.config.as_deref(), plant)?;
    let origin = args
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from("<built-in nominal set>"));
    let text = config_out::render(
        &base,
        &origin,
        &update,
        &report.header(&args.input, &origin),
    )?;
    config_out::write(&args.out, &text)?;
    eprintln!("ehs-sim identify: wrote {}", args.out.display());
    Ok(())
}
