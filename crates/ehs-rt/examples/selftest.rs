//! Runs the ehs-rt selftest (the control loop without I/O) and prints the result.
//!
//! ```text
//! cargo run --release -p ehs-rt --example selftest -- \
//!     [--duration S] [--priority N] [--period-us N] [--cpu N] [--json]
//! ```
//!
//! Exit status: 0 if the start-up gate passed and no deadline fault occurred, 2 if not,
//! 1 on an error.

use std::process::ExitCode;
use std::time::Duration;

use ehs_rt::{RtConfig, selftest};

const USAGE: &str =
    "usage: selftest [--duration S] [--priority N] [--period-us N] [--cpu N] [--json]";

struct Args {
    cfg: RtConfig,
    duration: Duration,
    json: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        cfg: RtConfig::default(),
        duration: Duration::from_secs(10),
        json: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--json" {
            args.json = true;
            continue;
        }
        let value = it
            .next()
            .ok_or_else(|| format!("{flag} needs a value\n{USAGE}"))?;
        let bad = |e: &dyn std::fmt::Display| format!("{flag} {value}: {e}");
        match flag.as_str() {
            "--duration" => {
                let s: f64 = value.parse().map_err(|e| bad(&e))?;
                args.duration = Duration::try_from_secs_f64(s).map_err(|e| bad(&e))?;
            }
            "--priority" => args.cfg.priority = value.parse().map_err(|e| bad(&e))?,
            "--period-us" => {
                let us: f64 = value.parse().map_err(|e| bad(&e))?;
                args.cfg.period_s = us * 1e-6;
            }
            "--cpu" => args.cfg.cpu = Some(value.parse().map_err(|e| bad(&e))?),
            _ => return Err(format!("unknown argument {flag}\n{USAGE}")),
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(args) => args,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(1);
        }
    };
    let result = match selftest(&args.cfg, args.duration) {
        Ok(result) => result,
        Err(e) => {
            eprintln!("selftest failed: {e}");
            return ExitCode::from(1);
        }
    };
    if args.json {
        match serde_json::to_string_pretty(&result) {
            Ok(json) => println!("{json}"),
            Err(e) => {
                eprintln!("cannot encode the result: {e}");
                return ExitCode::from(1);
            }
        }
    } else {
        println!("{result}");
    }
    if result.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    }
}
