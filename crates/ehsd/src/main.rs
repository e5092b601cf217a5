//! `ehsd`: the SMC-SP controller daemon of the hip actuator.
//!
//! `ehsd --config FILE [--duration S] [--summary FILE.json]` runs the daemon; with
//! `--duration` it arms, starts the configured trajectory, runs that long, stops cleanly
//! and writes the summary; `--plots DIR` plots the run. `ehsd selftest` runs the real-time loop without I/O and
//! reports latency like cyclictest.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ehsd::supervisor::{Daemon, LoadedConfig, RunOptions, exit, signals};
use tracing::{error, info};

#[derive(Parser)]
#[command(
    name = "ehsd",
    version,
    about = "SMC-SP controller daemon of the hydraulic hip actuator"
)]
struct Cli {
    /// Configuration file (default /etc/ehsd/ehsd.toml; `selftest` without it uses the
    /// default `[realtime]` settings).
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    /// Run the configured trajectory this long (s, at most 86400), stop and exit.
    #[arg(long, value_parser = parse_duration, allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Write the run's summary (JSON) here.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Write plots of the run (angle, error, current, latency) to DIR/ehsd-run.{png,svg}
    /// when it ends.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Record the run as MCAP to FILE (instead of `[telemetry] mcap_path`; `{start}` in
    /// the name is the start time): every period, the events, the configuration.
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    #[command(subcommand)]
    command: Option<Sub>,
}

#[derive(Subcommand)]
enum Sub {
    /// Run the real-time loop without I/O at the configured priority and period and
    /// report the wake-up latency and the start-up report (like cyclictest).
    Selftest {
        /// Seconds to run (at most 86400).
        #[arg(long, default_value_t = 10.0, value_parser = parse_duration, allow_hyphen_values = true)]
        duration: f64,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// The log: to the journal under systemd, else to stderr, with colours only on a terminal
/// and without `NO_COLOR` (<https://no-color.org>). Whether it goes to the journal.
fn init_logging() -> bool {
    use tracing_subscriber::prelude::*;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let journald = std::env::var_os("JOURNAL_STREAM").and_then(|_| tracing_journald::layer().ok());
    let to_journal = journald.is_some();
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    let fmt = journald.is_none().then(|| {
        tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_ansi(colour)
            .with_target(false)
    });
    tracing_subscriber::registry()
        .with(filter)
        .with(journald)
        .with(fmt)
        .init();
    to_journal
}

/// A `--duration`: a number of seconds in (0, 86400]; anything else is a usage error
/// (exit 2, like every other bad argument).
fn parse_duration(text: &str) -> Result<f64, String> {
    let d: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a number of seconds"))?;
    if !(d.is_finite() && d > 0.0 && d <= 86_400.0) {
        return Err(format!(
            "must be more than 0 and at most 86400 s, got {text}"
        ));
    }
    Ok(d)
}

/// The installed daemon's configuration file.
const DEFAULT_CONFIG: &str = "/etc/ehsd/ehsd.toml";

/// Runs the command; the exit status of a run that ended (errors are returned).
fn run(cli: Cli) -> Result<u8> {
    if let Some(Sub::Selftest { duration, json }) = cli.command {
        // The real-time loop alone: a configuration only for its [realtime] settings.
        let realtime = match &cli.config {
            Some(path) => {
                LoadedConfig::load(path)
                    .map_err(|e| exit::refused(e.into()))?
                    .config
                    .realtime
            }
            None => ehs_rt::RtConfig::default(),
        };
        let result = ehs_rt::selftest(&realtime, Duration::from_secs_f64(duration))?;
        if json {
            println!("{}", serde_json::to_string_pretty(&result)?);
        } else {
            println!("{result}");
        }
        return Ok(if result.passed() { 0 } else { 2 });
    }
    let config_path = cli
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_CONFIG));
    let loaded = LoadedConfig::load(&config_path).map_err(|e| exit::refused(e.into()))?;
    let duration_s = cli.duration;
    let signals = signals::listen()?;
    info!(config = %config_path.display(), "starting");
    let mut daemon = Daemon::start(
        loaded,
        RunOptions {
            config_path,
            duration_s,
            live: std::io::stderr().is_terminal(),
            plots: cli.plots.clone(),
            mcap: cli.mcap.clone(),
            summary: cli.summary.clone(),
        },
    )?;
    let summary = daemon.run(&signals)?;
    let json = serde_json::to_string_pretty(&summary)?;
    if duration_s.is_some() {
        println!("{json}");
    }
    if let Some(path) = &cli.summary {
        std::fs::write(path, &json).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(summary.exit_status())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let to_journal = init_logging();
    match run(cli) {
        Ok(status) => ExitCode::from(status),
        Err(e) => {
            let line = e
                .chain()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(": ");
            // One line per fatal error: the journal's (with its priority), or stderr's.
            if to_journal {
                error!("{line}");
            } else {
                eprintln!("ehsd: error: {line}");
            }
            ExitCode::from(exit::of_error(&e))
        }
    }
}
