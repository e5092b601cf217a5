//! `ehs-sim compare`: every controller at every dead time in closed loop, on the nominal,
//! a mismatched or a file's plant, with noise and pushes; metrics, CSVs and plots.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use ehs_config::Config;
use ehs_control::ControllerKind;
use ehs_model::PlantParams;
use ehs_trajectory::TrajectorySpec;

use crate::closed_loop::DeadTimeDrift;
use crate::disturbance::Disturbance;
use crate::noise::NoiseSpec;
use crate::report::{self, Figure};
use crate::study::{Plan, PlantDeadTime, RunRecord, trajectory_name};
use crate::{mismatch, progress};

/// Command-line arguments of `compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Configuration file: the controller's model, gains and limits (default: the
    /// built-in nominal set, as config/ehsd.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The simulated plant: every [plant] key (dead time included) from this file; the
    /// controller keeps --config, and --delays sets only the dead time it assumes.
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// sine | step | gait | excitation | FILE.csv (default: the config's [reference]
    /// trajectory).
    #[arg(long)]
    pub trajectory: Option<String>,
    /// Dead times the controller assumes (and, without --plant, the simulated plant's
    /// too), s, comma-separated; whole control periods.
    #[arg(long, default_value = "0,0.05,0.1", allow_hyphen_values = true)]
    pub delays: String,
    /// Controllers, comma-separated: smc, smc-sp, pid-sp.
    #[arg(long, default_value = "smc,smc-sp,pid-sp")]
    pub controllers: String,
    /// Simulated time per run in seconds (default: 5 s, or the trajectory's length if
    /// longer).
    #[arg(long, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Scale [plant] keys of the simulated plant only, e.g. beta_e=0.7,J=1.2 or
    /// dead_time_s=1.05 (on top of --plant).
    #[arg(long)]
    pub mismatch: Option<String>,
    /// White Gaussian noise on the measured outputs: angle=STD_RAD[,pressure=STD_PA].
    #[arg(long)]
    pub noise: Option<String>,
    /// Seed of the noise (every controller of one compare sees the same sequence).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// External torque on the joint (positive towards positive angles):
    /// pulse:t=S,torque=NM,duration=S (repeatable) or a time_s,torque_nm CSV file.
    #[arg(long)]
    pub disturbance: Vec<String>,
    /// A sinusoidal drift of the simulated plant's dead time: AMPLITUDE_S[,PERIOD_S]
    /// (period 10 s unless given).
    #[arg(long)]
    pub dead_time_drift: Option<String>,
    /// Output directory.
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
    /// Also write every run to this MCAP file: one `/<run>/telemetry` channel per run
    /// (ehsd's telemetry schema, for Foxglove and PlotJuggler), each run's metrics and
    /// the configuration as metadata and attachments.
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
}

/// Parses `--dead-time-drift AMPLITUDE_S[,PERIOD_S]`.
pub fn parse_drift(s: &str) -> Result<DeadTimeDrift> {
    let mut parts = s.split(',').map(str::trim);
    let num = |p: Option<&str>, what: &str| -> Result<Option<f64>> {
        p.map(|v| {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .with_context(|| {
                    format!("--dead-time-drift: {what} '{v}' is not a number of seconds")
                })
        })
        .transpose()
    };
    let amplitude_s = num(parts.next(), "amplitude")?.unwrap_or(0.0);
    let period_s = num(parts.next(), "period")?.unwrap_or(10.0);
    if parts.next().is_some() {
        bail!("--dead-time-drift: expected AMPLITUDE_S[,PERIOD_S], got '{s}'");
    }
    if !(0.0..=0.1).contains(&amplitude_s.abs()) || period_s <= 0.0 {
        bail!("--dead-time-drift: amplitude must be within 0.1 s and the period > 0 s");
    }
    Ok(DeadTimeDrift {
        amplitude_s,
        period_s,
    })
}

/// Parses `--delays`: whole control periods (the predictor's history is whole samples),
/// each once.
pub fn parse_delays(s: &str, period_s: f64) -> Result<Vec<f64>> {
    let mut delays: Vec<f64> = Vec::new();
    for d in s.split(',') {
        let v: f64 = d
            .trim()
            .parse()
            .with_context(|| format!("--delays: '{d}' is not a number of seconds"))?;
        if !(0.0..=1.0).contains(&v) {
            bail!("--delays: {v} s is outside 0..=1 s");
        }
        let periods = v / period_s;
        if (periods - periods.round()).abs() > 1e-6 {
            bail!(
                "--delays: {v} s is not a whole number of control periods ({period_s} s): the \
                 controller's dead time is whole periods (a plant's need not be: use --plant \
                 or --mismatch dead_time_s=FACTOR)"
            );
        }
        if delays.iter().any(|&e| (e - v).abs() < 0.5 * period_s) {
            bail!("--delays: {v} s is given twice");
        }
        delays.push(v);
    }
    Ok(delays)
}

/// Parses `--controllers`.
pub fn parse_controllers(s: &str) -> Result<Vec<ControllerKind>> {
    s.split(',')
        .map(|c| {
            ControllerKind::from_name(c.trim()).with_context(|| {
                format!("--controllers: unknown controller '{c}' (known: smc, smc-sp, pid-sp)")
            })
        })
        .collect()
}

/// The simulated plant and where its dead time comes from.
fn true_plant(args: &CompareArgs, config: &Config) -> Result<(PlantParams, PlantDeadTime)> {
    let factors = match &args.mismatch {
        Some(m) => mismatch::parse(m).map_err(anyhow::Error::msg)?,
        None => Vec::new(),
    };
    let base = match &args.plant {
        Some(p) => {
            Config::load(p)
                .with_context(|| format!("--plant {}", p.display()))?
                .plant
        }
        None => config.plant.clone(),
    };
    let plant = mismatch::apply(&base, &factors).map_err(anyhow::Error::msg)?;
    let factor = mismatch::dead_time_factor(&factors);
    let dead_time = match &args.plant {
        Some(_) => {
            let s = plant.dead_time_s * factor;
            if !(0.0..=1.0).contains(&s) {
                bail!("--mismatch dead_time_s: the plant's dead time {s} s is outside 0..=1 s");
            }
            PlantDeadTime::Fixed(s)
        }
        None => PlantDeadTime::Delay { factor },
    };
    Ok((plant, dead_time))
}

/// Runs `compare`.
pub fn run(args: &CompareArgs) -> Result<()> {
    let config = crate::load_config(args.config.as_deref())?;
    let spec: TrajectorySpec = match &args.trajectory {
        Some(t) => t.parse().with_context(|| "--trajectory")?,
        None => config.reference.trajectory.clone(),
    };
    let trajectory = spec
        .build_within(&config.reference, &config.path_limits())
        .context("cannot build the trajectory")?;
    let delays = parse_delays(&args.delays, config.controller.period_s)?;
    let controllers = parse_controllers(&args.controllers)?;
    let (plant, plant_dead_time) = true_plant(args, &config)?;
    let noise = match &args.noise {
        Some(n) => NoiseSpec::parse(n, args.seed).map_err(anyhow::Error::msg)?,
        None => NoiseSpec::default(),
    };
    let disturbance = Disturbance::from_args(&args.disturbance)?;
    let drift = match &args.dead_time_drift {
        Some(d) => parse_drift(d)?,
        None => DeadTimeDrift::default(),
    };
    let duration_s = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 && d <= 3600.0 => d,
        Some(d) => bail!("--duration: {d} s must be in (0, 3600]"),
        None => trajectory.nominal_duration_s().max(5.0),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output directory {}", args.out.display()))?;

    let plan = Plan {
        config: &config,
        true_plant: &plant,
        plant_dead_time,
        noise,
        disturbance: &disturbance,
        drift,
        trajectory: trajectory.as_ref(),
        spec: &spec,
        delays_s: &delays,
        controllers: &controllers,
        duration_s,
    };
    eprintln!(
        "ehs-sim: {} runs of {duration_s} s ({} trajectory{})",
        plan.len(),
        trajectory_name(&spec),
        describe(args)
    );
    let runs = plan.execute(progress::printer());
    print!("{}", report::table(&runs));
    write_outputs(&args.out, &spec, &delays, &runs)?;
    if let Some(path) = &args.mcap {
        let files: Vec<&Path> = [&args.config, &args.plant]
            .into_iter()
            .flatten()
            .map(PathBuf::as_path)
            .collect();
        let command: Vec<String> = std::env::args().collect();
        report::write_mcap(path, &runs, &files, &command.join(" "))?;
        eprintln!("ehs-sim: wrote {} ({} runs)", path.display(), runs.len());
    }
    Ok(())
}

/// What the run adds to the nominal case, for the first line.
fn describe(args: &CompareArgs) -> String {
    let mut parts = Vec::new();
    if let Some(p) = &args.plant {
        parts.push(format!("plant {}", p.display()));
    }
    if let Some(m) = &args.mismatch {
        parts.push(format!("plant mismatch {m}"));
    }
    if let Some(n) = &args.noise {
        parts.push(format!("noise {n} (seed {})", args.seed));
    }
    for d in &args.disturbance {
        parts.push(format!("disturbance {d}"));
    }
    if let Some(d) = &args.dead_time_drift {
        parts.push(format!("dead-time drift {d}"));
    }
    parts.iter().map(|p| format!(", {p}")).collect()
}

fn write_outputs(
    out: &Path,
    spec: &TrajectorySpec,
    delays: &[f64],
    runs: &[RunRecord],
) -> Result<()> {
    let json = out.join("metrics.json");
    std::fs::write(&json, report::metrics_json(runs))
        .with_context(|| format!("cannot write {}", json.display()))?;
    for r in runs {
        report::write_csv(&out.join(format!("{}.csv", r.label())), r)?;
    }
    let name = trajectory_name(spec);
    for &d in delays {
        let group: Vec<&RunRecord> = runs.iter().filter(|r| r.delay_s == d).collect();
        report::plot(
            &group,
            &format!("{name} trajectory, dead time {d} s"),
            Figure::All,
            |r| r.controller.name().to_owned(),
            &out.join(format!("{name}_d{d:.3}")),
        )?;
    }
    eprintln!(
        "ehs-sim: wrote {} (metrics.json, {} CSV files, plots)",
        out.display(),
        runs.len()
    );
    Ok(())
}
