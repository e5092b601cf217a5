//! `ehs-sim paper`: the paper's experiments (Figs. 4-9) on the simulated plant, plus the
//! robustness study under model mismatch, as figures and a markdown results page.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_control::ControllerKind;
use ehs_model::PlantParams;
use ehs_trajectory::TrajectorySpec;

use crate::disturbance::Disturbance;
use crate::mismatch;
use crate::noise::NoiseSpec;
use crate::report::{self, Figure};
use crate::study::{Plan, PlantDeadTime, RunRecord};

/// The mismatch of the robustness study (the simulated plant only).
pub const MISMATCH: &str = "beta_e=0.7,J=1.2,Ci=3,Ce=3,gravity_torque=1.2,B=1.5";
/// Cut-off of the filtered Smith predictor in the robustness study, Hz (with the lead
/// over the dead time, see docs/model.md).
pub const FILTER_HZ: f64 = 5.0;
/// Simulated time of each run, s.
const DURATION_S: f64 = 8.0;

fn study(
    config: &Config,
    true_plant: &PlantParams,
    spec: &TrajectorySpec,
    delays: &[f64],
    controllers: &[ControllerKind],
    progress: &(dyn Fn(usize, usize, &RunRecord) + Sync),
) -> Result<Vec<RunRecord>> {
    let trajectory = spec.build(&config.reference)?;
    let no_push = Disturbance::default();
    let plan = Plan {
        config,
        true_plant,
        plant_dead_time: PlantDeadTime::Delay { factor: 1.0 },
        noise: NoiseSpec::default(),
        disturbance: &no_push,
        trajectory: trajectory.as_ref(),
        spec,
        delays_s: delays,
        controllers,
        duration_s: DURATION_S.max(trajectory.nominal_duration_s()),
    };
    Ok(plan.execute(progress))
}

fn md_table(out: &mut String, runs: &[(&str, &RunRecord)]) {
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

fn pick(runs: &[RunRecord], kind: ControllerKind, delay: f64) -> Option<&RunRecord> {
    runs.iter()
        .find(|r| r.controller == kind && r.delay_s == delay)
}

/// Runs the experiments and writes `out/results.md` and `out/figures/`.
pub fn generate(out: &Path, progress: &(dyn Fn(usize, usize, &RunRecord) + Sync)) -> Result<()> {
    let figures = out.join("figures");
    std::fs::create_dir_all(&figures)
        .with_context(|| format!("cannot create {}", figures.display()))?;
    let config = Config::default();
    let delays = [0.0, 0.05, 0.1];
    let both = [ControllerKind::Smc, ControllerKind::SmcSp];
    let sine = study(
        &config,
        &config.plant,
        &TrajectorySpec::Sine,
        &delays,
        &both,
        progress,
    )?;
    let step = study(
        &config,
        &config.plant,
        &TrajectorySpec::Step,
        &delays,
        &both,
        progress,
    )?;

    let mismatched = mismatch::apply(
        &config.plant,
        &mismatch::parse(MISMATCH).map_err(anyhow::Error::msg)?,
    )
    .map_err(anyhow::Error::msg)?;
    let sp = [ControllerKind::SmcSp];
    let plain = study(
        &config,
        &mismatched,
        &TrajectorySpec::Sine,
        &delays[1..],
        &sp,
        progress,
    )?;
    let mut filtered_config = config.clone();
    filtered_config.controller.predictor.filter_hz = FILTER_HZ;
    filtered_config.controller.predictor.lead = true;
    let filtered = study(
        &filtered_config,
        &mismatched,
        &TrajectorySpec::Sine,
        &delays[1..],
        &sp,
        progress,
    )?;

    let name = |r: &RunRecord| r.controller.name().to_owned();
    let name_delay = |r: &RunRecord| format!("{} {} s", r.controller.name(), r.delay_s);
    let fig =
        |runs: Vec<&RunRecord>,
         title: &str,
         figure,
         label: &dyn Fn(&RunRecord) -> String,
         file: &str| { report::plot(&runs, title, figure, label, &figures.join(file)) };
    let sel = |runs: &'_ [RunRecord], pairs: &[(ControllerKind, f64)]| -> Vec<RunRecord> {
        pairs
            .iter()
            .filter_map(|&(k, d)| pick(runs, k, d).cloned())
            .collect()
    };
    use ControllerKind::{Smc, SmcSp};
    let f4 = sel(&sine, &[(Smc, 0.1), (SmcSp, 0.1)]);
    fig(
        f4.iter().collect(),
        "Fig. 4: sine, dead time 0.1 s",
        Figure::Angle,
        &name,
        "fig4_sine_delay_0.1",
    )?;
    let f5 = sel(&sine, &[(Smc, 0.05), (SmcSp, 0.05)]);
    fig(
        f5.iter().collect(),
        "Fig. 5: sine, dead time 0.05 s",
        Figure::Angle,
        &name,
        "fig5_sine_delay_0.05",
    )?;
    let f6 = sel(
        &sine,
        &[(Smc, 0.05), (Smc, 0.1), (SmcSp, 0.05), (SmcSp, 0.1)],
    );
    fig(
        f6.iter().collect(),
        "Fig. 6: sine",
        Figure::Error,
        &name_delay,
        "fig6_sine_error",
    )?;
    let f6b = sel(&sine, &[(SmcSp, 0.0), (SmcSp, 0.05), (SmcSp, 0.1)]);
    fig(
        f6b.iter().collect(),
        "Fig. 6 (detail): sine, SMC-SP",
        Figure::Error,
        &name_delay,
        "fig6b_sine_error_smc_sp",
    )?;
    let f7 = sel(&step, &[(Smc, 0.0), (Smc, 0.05), (Smc, 0.1)]);
    fig(
        f7.iter().collect(),
        "Fig. 7: steps, SMC",
        Figure::Angle,
        &name_delay,
        "fig7_step_smc",
    )?;
    let f8 = sel(&step, &[(SmcSp, 0.0), (SmcSp, 0.05), (SmcSp, 0.1)]);
    fig(
        f8.iter().collect(),
        "Fig. 8: steps, SMC-SP",
        Figure::Angle,
        &name_delay,
        "fig8_step_smc_sp",
    )?;
    let f9 = sel(&step, &[(Smc, 0.1), (SmcSp, 0.1)]);
    fig(
        f9.iter().collect(),
        "Fig. 9: control signal, steps, dead time 0.1 s",
        Figure::Current,
        &name,
        "fig9_control_signal",
    )?;
    let mut robust: Vec<RunRecord> = Vec::new();
    for (runs, tag) in [(&plain, "plain SP"), (&filtered, "filtered SP")] {
        for r in runs.iter() {
            let mut r = r.clone();
            r.trajectory = tag.to_owned();
            robust.push(r);
        }
    }
    let robust_label = |r: &RunRecord| format!("{} {} s", r.trajectory, r.delay_s);
    fig(
        robust.iter().collect(),
        "Mismatched plant, SMC-SP plain vs filtered predictor",
        Figure::Error,
        &robust_label,
        "fig10_mismatch_error",
    )?;

    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Results: the paper's experiments on the simulated plant\n"
    );
    let _ = writeln!(
        md,
        "Regenerate with `cargo run --release -p ehs-sim -- paper --out docs` (figures in `docs/figures/`, PNG and SVG). Every run: nominal plant of `config/ehsd.toml` (docs/model.md), controller at 1 kHz, RK4 with 10 substeps per period, the dead time on the measured output (angle and load pressure), {DURATION_S} s simulated. Errors are of the true plant angle against the reference; RMS and peak over t >= 1 s. The paper's own tables and numbers are lost, so the comparison is qualitative: the figures correspond to the paper's Figs. 4-9.\n"
    );
    let _ = writeln!(
        md,
        "## Sine tracking (Figs. 4-6)\n\nReference 10 ± 20 deg at 1 Hz.\n"
    );
    let rows: Vec<(&str, &RunRecord)> = sine.iter().map(|r| (r.controller.name(), r)).collect();
    md_table(&mut md, &rows);
    let _ = writeln!(
        md,
        "![Fig. 4](figures/fig4_sine_delay_0.1.png)\n\n![Fig. 5](figures/fig5_sine_delay_0.05.png)\n\n![Fig. 6](figures/fig6_sine_error.png)\n\n![Fig. 6 detail](figures/fig6b_sine_error_smc_sp.png)\n"
    );
    let _ = writeln!(
        md,
        "## Step positioning (Figs. 7-9)\n\nSteps 0 → 20 → -10 → 10 deg every 2 s, each shaped by a 0.25 s seventh-order transition (a raw step has no derivatives for the law). Overshoot, rise and settling (2 % band) per step, the worst step reported.\n"
    );
    let rows: Vec<(&str, &RunRecord)> = step.iter().map(|r| (r.controller.name(), r)).collect();
    md_table(&mut md, &rows);
    let _ = writeln!(
        md,
        "![Fig. 7](figures/fig7_step_smc.png)\n\n![Fig. 8](figures/fig8_step_smc_sp.png)\n\n![Fig. 9](figures/fig9_control_signal.png)\n"
    );
    let _ = writeln!(
        md,
        "## Robustness to model mismatch\n\nThe simulated plant is changed with `--mismatch {MISMATCH}` (bulk modulus -30 %, inertia +20 %, leakage x3, gravity +20 %, damping +50 %); the controller keeps the nominal model. Plain Smith predictor versus the filtered one (the angle correction extrapolated linearly over the dead time, then a first-order filter at {FILTER_HZ} Hz: `[controller.predictor] lead = true, filter_hz = {FILTER_HZ}`).\n"
    );
    let rows: Vec<(&str, &RunRecord)> = plain
        .iter()
        .map(|r| ("smc-sp (plain)", r))
        .chain(filtered.iter().map(|r| ("smc-sp (filtered)", r)))
        .collect();
    md_table(&mut md, &rows);
    let _ = writeln!(md, "![Mismatch](figures/fig10_mismatch_error.png)\n");
    md.push_str(include_str!("paper_notes.md"));
    let path = out.join("results.md");
    std::fs::write(&path, md).with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!(
        "ehs-sim: wrote {} and {}",
        path.display(),
        figures.display()
    );
    Ok(())
}
