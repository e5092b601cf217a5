//! `ehs-sim robustness --out DIR`: the robust SMC-SP on the whole matrix of plants,
//! dead times, noise and pushes nobody tuned it for, on seeded random rigs, and the
//! trade-off its correction bandwidth sets; a markdown page and figures.

mod figures;
mod identification;
mod markdown;
mod matrix;
mod rigs;
mod scenario;
mod tradeoff;
mod verdict;

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use ehs_config::Config;

use crate::paper::paper_config;
use markdown::{Extras, Row};
use scenario::{Outcome, Scenario};
use verdict::Verdict;

/// Command-line arguments of `robustness`.
#[derive(Args, Debug)]
pub struct RobustnessArgs {
    /// Output directory: robustness.md and figures/ are written there.
    #[arg(long, default_value = "out/robustness")]
    pub out: PathBuf,
    /// Seed of the random rigs.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How many random rigs (each runs on the sine and the gait).
    #[arg(long, default_value_t = 8)]
    pub rigs: usize,
}

/// Cases drawn in the figure, by name.
const FIGURE_CASES: [&str; 5] = [
    "Kv=0.8",
    "dead time +10 ms",
    "combined, gait",
    "angle noise 1e-3 rad",
    "push 20 N m, 0.2 s",
];

/// Runs the matrix and writes the page.
pub fn run(args: &RobustnessArgs) -> Result<()> {
    let figures_dir = args.out.join("figures");
    std::fs::create_dir_all(&figures_dir)
        .with_context(|| format!("cannot create {}", figures_dir.display()))?;
    let config = Config::default();
    let paper = paper_config();
    let mut cases = matrix::scenarios();
    cases.extend(rigs::rigs(args.seed, args.rigs));
    let total = cases.len();
    let mut outcomes: Vec<Outcome> = Vec::with_capacity(total);
    for (i, s) in cases.iter().enumerate() {
        let with_paper = FIGURE_CASES.contains(&s.name.as_str());
        let o = s.run(&config, with_paper.then_some(&paper))?;
        eprintln!(
            "[{}/{total}] {}: {:.4} deg (PID-SP {:.4})",
            i + 1,
            s.name,
            o.robust.metrics.rmse_deg.unwrap_or(f64::NAN),
            o.pid.metrics.rmse_deg.unwrap_or(f64::NAN)
        );
        outcomes.push(o);
    }
    let rows = judge(&cases, &outcomes);
    eprintln!("ehs-sim: identification: a 20 s excitation log of a mismatched rig...");
    let scratch = std::env::temp_dir().join(format!("ehs-sim-robustness-{}", std::process::id()));
    std::fs::create_dir_all(&scratch)
        .with_context(|| format!("cannot create {}", scratch.display()))?;
    let identified = identification::run(&config, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    let identified = identified?;
    eprintln!("ehs-sim: the correction bandwidth's trade-off...");
    let tradeoff = tradeoff::sweep(&config)?;
    let shown: Vec<(&str, &Outcome)> = FIGURE_CASES
        .iter()
        .filter_map(|name| {
            cases
                .iter()
                .position(|s| s.name == *name)
                .map(|i| (*name, &outcomes[i]))
        })
        .collect();
    figures::cases(&shown, &figures_dir.join("robustness_cases"))?;
    figures::tradeoff(&tradeoff, &figures_dir.join("robustness_tradeoff"))?;
    let push_blind = cases
        .iter()
        .position(|s| s.name == "push 20 N m, 0.2 s")
        .map(|i| blind_window(&outcomes[i]));
    let command = format!(
        "cargo run --release -p ehs-sim -- robustness --out {} --seed {} --rigs {}",
        args.out.display(),
        args.seed,
        args.rigs
    );
    let page = markdown::page(
        &rows,
        &Extras {
            tradeoff: &tradeoff,
            chosen_hz: config.controller.predictor.correction_hz,
            push_blind,
            seed: args.seed,
            command: &command,
            identification: &identified,
        },
    );
    let path = args.out.join("robustness.md");
    std::fs::write(&path, page).with_context(|| format!("cannot write {}", path.display()))?;
    let met = rows.iter().filter(|r| r.verdict.met()).count()
        + usize::from(markdown::identification_met(&identified));
    eprintln!(
        "ehs-sim: {met} of {} targets met; wrote {} and {}",
        rows.len() + 1,
        path.display(),
        figures_dir.display()
    );
    for r in rows.iter().filter(|r| !r.verdict.met()) {
        eprintln!(
            "  short: {}: {}",
            r.scenario.name,
            r.verdict.short.join("; ")
        );
    }
    Ok(())
}

/// Every case judged, the current's total variation against its reference case's.
fn judge<'a>(cases: &'a [Scenario], outcomes: &[Outcome]) -> Vec<Row<'a>> {
    let tv_of = |name: &str| {
        cases
            .iter()
            .position(|s| s.name == name)
            .map(|i| outcomes[i].robust.metrics.control_tv)
    };
    cases
        .iter()
        .zip(outcomes)
        .map(|(s, o)| Row {
            scenario: s,
            verdict: Verdict::judge(
                s,
                o,
                tv_of(s.target.tv_reference.unwrap_or(matrix::NOMINAL)),
            ),
        })
        .collect()
}

/// The push case's error when the controller first sees the push (one dead time
/// after it began), deg, and the RMS that window alone gives over the evaluated time.
fn blind_window(o: &Outcome) -> (f64, f64) {
    let (start, end) = (2.0, 2.0 + scenario::DELAY_S);
    let samples = &o.robust.samples;
    let err = |s: &crate::closed_loop::Sample| (s.theta_true_rad - s.ref_rad).to_degrees();
    let window: Vec<f64> = samples
        .iter()
        .filter(|s| s.t_s >= start && s.t_s < end)
        .map(err)
        .collect();
    let evaluated = samples
        .iter()
        .filter(|s| s.t_s >= crate::metrics::SETTLE_IN_S)
        .count()
        .max(1);
    let peak = window.last().map_or(0.0, |e| e.abs());
    let rms = (window.iter().map(|e| e * e).sum::<f64>() / evaluated as f64).sqrt();
    (peak, rms)
}
