//! The results page.

use std::fmt::Write as _;

use super::experiments::{DURATION_S, Experiments, MISMATCH};
use crate::study::RunRecord;

fn table(out: &mut String, runs: &[(&str, &RunRecord)]) {
    let f = |x: Option<f64>, d: usize| x.map_or_else(|| "–".into(), |v| format!("{v:.d$}"));
    let _ = writeln!(
        out,
        "| controller | delay (s) | RMS error (deg) | peak error (deg) | steady-state error (deg) | overshoot (%) | rise time (s) | settling time (s) | TV(u) (A) | stable |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for (name, r) in runs {
        let m = &r.metrics;
        let _ = writeln!(
            out,
            "| {name} | {:.2} | {} | {} | {} | {} | {} | {} | {:.4} | {} |",
            r.delay_s,
            f(m.rmse_deg, 4),
            f(m.max_abs_err_deg, 4),
            f(m.steady_state_err_deg, 4),
            f(m.overshoot_pct, 2),
            f(m.rise_time_s, 3),
            f(m.settling_time_s, 3),
            m.control_tv,
            if m.stable { "yes" } else { "**no**" }
        );
    }
    out.push('\n');
}

fn named(runs: &[RunRecord]) -> Vec<(&str, &RunRecord)> {
    runs.iter().map(|r| (r.controller.name(), r)).collect()
}

/// The page as markdown.
pub fn page(runs: &Experiments) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Results: the paper's experiments on the simulated plant\n\n\
         Regenerate with `cargo run --release -p ehs-sim -- paper --out docs` (figures in \
         `docs/figures/`, PNG and SVG). Every run: nominal plant of `config/ehsd.toml` \
         (docs/model.md), controller at 1 kHz, RK4 with 10 substeps per period, the dead time \
         on the measured output (angle and load pressure), {DURATION_S} s simulated. Errors \
         are of the true plant angle against the reference; RMS and peak over t >= 1 s. The \
         paper's own tables and numbers are lost, so the comparison is qualitative: the \
         figures correspond to the paper's Figs. 4-9. These runs use the paper's controller: \
         the fixed nominal model and the plain Smith predictor (`[controller.adaptation] \
         enabled = false`, `[controller.predictor] correction_hz = 0`); the project's default \
         is the robust SMC-SP of [robust-control.md](robust-control.md), compared in the last \
         section and in [robustness.md](robustness.md).\n"
    );
    let _ = writeln!(
        md,
        "## Sine tracking (Figs. 4-6)\n\nReference 10 ± 20 deg at 1 Hz.\n"
    );
    table(&mut md, &named(&runs.sine));
    let _ = writeln!(
        md,
        "![Fig. 4](figures/fig4_sine_delay_0.1.png)\n\n![Fig. 5](figures/fig5_sine_delay_0.05.png)\n\n![Fig. 6](figures/fig6_sine_error.png)\n\n![Fig. 6 detail](figures/fig6b_sine_error_smc_sp.png)\n"
    );
    let _ = writeln!(
        md,
        "## Step positioning (Figs. 7-9)\n\nSteps 0 → 20 → -10 → 10 deg every 2 s, each shaped by a 0.25 s seventh-order transition (a raw step has no derivatives for the law). Overshoot, rise and settling (2 % band) per step, the worst step reported.\n"
    );
    table(&mut md, &named(&runs.step));
    let _ = writeln!(
        md,
        "![Fig. 7](figures/fig7_step_smc.png)\n\n![Fig. 8](figures/fig8_step_smc_sp.png)\n\n![Fig. 9](figures/fig9_control_signal.png)\n"
    );
    let _ = writeln!(
        md,
        "## Robustness to model mismatch\n\nThe simulated plant is changed with `--mismatch {MISMATCH}` (bulk modulus -30 %, inertia +20 %, leakage x3, gravity +20 %, damping +50 %); the controller keeps the nominal model. The paper's SMC-SP against the robust SMC-SP, which estimates the dead time, the flow gain, the leakage and the mechanics online and smooths its correction ([robust-control.md](robust-control.md)).\n"
    );
    let rows: Vec<(&str, &RunRecord)> = runs
        .paper_mismatched
        .iter()
        .map(|r| ("smc-sp (paper)", r))
        .chain(
            runs.robust_mismatched
                .iter()
                .map(|r| ("smc-sp (robust)", r)),
        )
        .collect();
    table(&mut md, &rows);
    let _ = writeln!(md, "![Mismatch](figures/fig10_mismatch_error.png)\n");
    md.push_str(include_str!("notes.md"));
    md
}
