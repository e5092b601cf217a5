//! `ehs-sim`: the offline simulator. `compare` runs controllers against the plant with
//! dead time, `plant` replays a current profile through the model, `paper` regenerates
//! the paper's figures.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use ehs_config::Config;
use ehs_control::ControllerKind;
use ehs_sim::report::{self, Figure};
use ehs_sim::study::{Plan, RunRecord};
use ehs_sim::{mismatch, paper, replay};
use ehs_trajectory::TrajectorySpec;

#[derive(Parser)]
#[command(
    name = "ehs-sim",
    version,
    about = "Offline simulator of the EHS hip actuator and its controllers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every controller at every dead time in closed loop; print and write metrics,
    /// CSV time series and plots.
    Compare {
        /// Configuration file (default: the built-in nominal set, as config/ehsd.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// sine | step | gait | FILE.csv (default: the config's [reference] trajectory).
        #[arg(long)]
        trajectory: Option<String>,
        /// Dead times in seconds, comma-separated.
        #[arg(long, default_value = "0,0.05,0.1", allow_hyphen_values = true)]
        delays: String,
        /// Controllers, comma-separated: smc, smc-sp, pid-sp.
        #[arg(long, default_value = "smc,smc-sp,pid-sp")]
        controllers: String,
        /// Simulated time per run in seconds (default: 5 s, or the trajectory's length
        /// if longer).
        #[arg(long, allow_hyphen_values = true)]
        duration: Option<f64>,
        /// Scale [plant] keys of the simulated plant only, e.g. beta_e=0.7,J=1.2.
        #[arg(long)]
        mismatch: Option<String>,
        /// Output directory.
        #[arg(long, default_value = "out/compare")]
        out: PathBuf,
    },
    /// Open-loop replay: integrate the plant for a `time_s,current_a` CSV (current held
    /// between samples) and write `time_s,theta_rad,omega_rad_s,pl_pa`.
    Plant {
        /// Input CSV with columns time_s,current_a.
        #[arg(long)]
        input: PathBuf,
        /// Output CSV.
        #[arg(long)]
        output: PathBuf,
        /// Configuration file (default: the built-in nominal set).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Regenerate the paper's figures (Figs. 4-9) and a markdown results table.
    Paper {
        /// Output directory: results.md and figures/ are written there.
        #[arg(long, default_value = "out/paper")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Compare {
            config,
            trajectory,
            delays,
            controllers,
            duration,
            mismatch,
            out,
        } => compare(CompareArgs {
            config,
            trajectory,
            delays,
            controllers,
            duration,
            mismatch,
            out,
        }),
        Command::Plant {
            input,
            output,
            config,
        } => load_config(config.as_deref())
            .and_then(|c| replay::replay_file(&c.plant, &input, &output)),
        Command::Paper { out } => paper::generate(&out, &progress_printer()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ehs-sim: error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line.
fn one_line(e: &anyhow::Error) -> String {
    e.chain()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(": ")
}

fn load_config(path: Option<&Path>) -> Result<Config> {
    match path {
        Some(p) => Ok(Config::load(p)?),
        None => Ok(Config::default()),
    }
}

struct CompareArgs {
    config: Option<PathBuf>,
    trajectory: Option<String>,
    delays: String,
    controllers: String,
    duration: Option<f64>,
    mismatch: Option<String>,
    out: PathBuf,
}

fn parse_delays(s: &str) -> Result<Vec<f64>> {
    let delays = s
        .split(',')
        .map(|d| {
            let v: f64 = d
                .trim()
                .parse()
                .with_context(|| format!("--delays: '{d}' is not a number of seconds"))?;
            if !(0.0..=1.0).contains(&v) {
                bail!("--delays: {v} s is outside 0..=1 s");
            }
            Ok(v)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(delays)
}

fn parse_controllers(s: &str) -> Result<Vec<ControllerKind>> {
    s.split(',')
        .map(|c| {
            ControllerKind::from_name(c.trim()).with_context(|| {
                format!("--controllers: unknown controller '{c}' (known: smc, smc-sp, pid-sp)")
            })
        })
        .collect()
}

/// Progress on stderr: a line per finished run.
fn progress_printer() -> impl Fn(usize, usize, &RunRecord) + Sync {
    let tty = std::io::stderr().is_terminal();
    move |done, total, r| {
        let rmse = r
            .metrics
            .rmse_deg
            .map_or_else(|| "-".into(), |v| format!("{v:.4}"));
        let line = format!(
            "[{done}/{total}] {} {} delay {:.3} s: rmse {rmse} deg{}",
            r.controller.name(),
            r.trajectory,
            r.delay_s,
            if r.metrics.stable { "" } else { " (unstable)" }
        );
        if tty {
            eprintln!("\x1b[2K{line}");
        } else {
            eprintln!("{line}");
        }
    }
}

fn compare(args: CompareArgs) -> Result<()> {
    let config = load_config(args.config.as_deref())?;
    let spec: TrajectorySpec = match &args.trajectory {
        Some(t) => t.parse().with_context(|| "--trajectory")?,
        None => config.reference.trajectory.clone(),
    };
    let trajectory = spec
        .build(&config.reference)
        .context("cannot build the trajectory")?;
    let delays = parse_delays(&args.delays)?;
    let controllers = parse_controllers(&args.controllers)?;
    let factors = match &args.mismatch {
        Some(m) => mismatch::parse(m).map_err(anyhow::Error::msg)?,
        None => Vec::new(),
    };
    let true_plant = mismatch::apply(&config.plant, &factors).map_err(anyhow::Error::msg)?;
    let duration_s = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 && d <= 3600.0 => d,
        Some(d) => bail!("--duration: {d} s must be in (0, 3600]"),
        None => trajectory.nominal_duration_s().max(5.0),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output directory {}", args.out.display()))?;

    let plan = Plan {
        config: &config,
        true_plant: &true_plant,
        trajectory: trajectory.as_ref(),
        spec: &spec,
        delays_s: &delays,
        controllers: &controllers,
        duration_s,
    };
    eprintln!(
        "ehs-sim: {} runs of {duration_s} s ({} trajectory{})",
        plan.len(),
        ehs_sim::study::trajectory_name(&spec),
        if factors.is_empty() {
            String::new()
        } else {
            format!(
                ", plant mismatch {}",
                args.mismatch.as_deref().unwrap_or("")
            )
        }
    );
    let runs = plan.execute(progress_printer());

    print!("{}", report::table(&runs));
    let json = args.out.join("metrics.json");
    std::fs::write(&json, report::metrics_json(&runs))
        .with_context(|| format!("cannot write {}", json.display()))?;
    for r in &runs {
        report::write_csv(&args.out.join(format!("{}.csv", r.label())), r)?;
    }
    for &d in &delays {
        let group: Vec<&RunRecord> = runs.iter().filter(|r| r.delay_s == d).collect();
        let name = format!("{}_d{d:.3}", ehs_sim::study::trajectory_name(&spec));
        let title = format!(
            "{} trajectory, dead time {d} s",
            ehs_sim::study::trajectory_name(&spec)
        );
        report::plot(
            &group,
            &title,
            Figure::All,
            |r| r.controller.name().to_owned(),
            &args.out.join(name),
        )?;
    }
    eprintln!(
        "ehs-sim: wrote {} (metrics.json, {} CSV files, plots)",
        args.out.display(),
        runs.len()
    );
    Ok(())
}
