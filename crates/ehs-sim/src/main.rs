//! `ehs-sim`: the offline simulator. `compare` runs controllers against the plant with
//! dead time, `plant` replays a current profile through the model, `paper` regenerates
//! the paper's figures.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ehs_sim::compare::{self, CompareArgs};
use ehs_sim::identify::{self, IdentifyArgs};
use ehs_sim::robustness::{self, RobustnessArgs};
use ehs_sim::{load_config, paper, progress, replay};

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
    Compare(CompareArgs),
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
    /// Identify the dead time and the model's parameter groups from a log (ehs-sim's
    /// per-run CSV or ehsd's telemetry); print a fit report, write the identified config.
    Identify(IdentifyArgs),
    /// Run the robust SMC-SP on the whole robustness matrix and seeded random rigs;
    /// write a markdown page and figures.
    Robustness(RobustnessArgs),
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
        Command::Compare(args) => compare::run(&args),
        Command::Plant {
            input,
            output,
            config,
        } => load_config(config.as_deref())
            .and_then(|c| replay::replay_file(&c.plant, &input, &output)),
        Command::Identify(args) => identify::run(&args),
        Command::Robustness(args) => robustness::run(&args),
        Command::Paper { out } => paper::generate(&out, &progress::printer()),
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
