//! The robustness page (docs/robustness.md).

use std::fmt::Write as _;

use super::identification::{Identification, RIG, RIG_DEAD_TIME_S};
use super::scenario::Scenario;
use super::tradeoff::Point;
use super::verdict::Verdict;

/// One judged case.
pub struct Row<'a> {
    /// The case.
    pub scenario: &'a Scenario,
    /// Its verdict.
    pub verdict: Verdict,
}

fn target_text(s: &Scenario) -> String {
    let t = &s.target;
    let mut parts = vec!["stable".to_owned()];
    if let Some(v) = t.rmse_max_deg {
        parts.push(format!("RMS <= {v}"));
    }
    if let Some(v) = t.peak_max_deg {
        parts.push(format!("peak <= {v}"));
    }
    if let Some(v) = t.tv_ratio_max {
        parts.push(format!("TV <= {v}x {}", t.tv_reference.unwrap_or("")));
    }
    if t.beats_pid {
        parts.push("< PID-SP".to_owned());
    }
    parts.join(", ")
}

fn table(md: &mut String, rows: &[&Row<'_>]) {
    let _ = writeln!(
        md,
        "| case | robust SMC-SP RMS (deg) | peak (deg) | current TV | PID-SP RMS (deg) | target | met |\n|---|---|---|---|---|---|---|"
    );
    for r in rows {
        let v = &r.verdict;
        let tv = v
            .tv_ratio
            .map_or_else(|| "–".into(), |x| format!("{x:.2}x"));
        let met = if v.met() {
            "yes".to_owned()
        } else {
            format!("**no**: {}", v.short.join("; "))
        };
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.4} | {tv} | {:.4} | {} | {met} |",
            r.scenario.name,
            v.rmse_deg,
            v.peak_deg,
            v.pid_rmse_deg,
            target_text(r.scenario)
        );
    }
    md.push('\n');
}

/// What the page needs besides the rows.
pub struct Extras<'a> {
    /// The trade-off sweep.
    pub tradeoff: &'a [Point],
    /// The bandwidth chosen, Hz.
    pub chosen_hz: f64,
    /// The push case's error at the end of the first blind window and the RMS that
    /// window alone gives over the evaluated time, deg.
    pub push_blind: Option<(f64, f64)>,
    /// The random rigs' seed.
    pub seed: u64,
    /// The command that wrote the page.
    pub command: &'a str,
    /// The identification case.
    pub identification: &'a Identification,
}

/// Largest identified dead-time error, s.
const IDENTIFIED_DEAD_TIME_ERROR_MAX_S: f64 = 1e-3;
/// Largest sine RMS with the identified config, deg.
const IDENTIFIED_RMSE_MAX_DEG: f64 = 0.05;
/// Least improvement over the nominal config.
const IDENTIFIED_RATIO_MIN: f64 = 5.0;

fn rmse(r: &crate::study::RunRecord) -> f64 {
    r.metrics.rmse_deg.unwrap_or(f64::INFINITY)
}

/// Whether the identification case met its target.
pub fn identification_met(i: &Identification) -> bool {
    (i.dead_time_s - RIG_DEAD_TIME_S).abs() <= IDENTIFIED_DEAD_TIME_ERROR_MAX_S
        && rmse(&i.identified) <= IDENTIFIED_RMSE_MAX_DEG
        && rmse(&i.nominal) >= IDENTIFIED_RATIO_MIN * rmse(&i.identified)
}

fn identification(md: &mut String, i: &Identification) {
    let (id, nom) = (rmse(&i.identified), rmse(&i.nominal));
    let _ = writeln!(
        md,
        "## identification\n\nA rig `--mismatch {RIG}` with a dead time of {RIG_DEAD_TIME_S} s \
         against the model's 0.1 s; a 20 s `excitation` log with the nominal config; \
         `ehs-sim identify`; then the sine on the same rig with the identified config and \
         with the nominal one (the robust SMC-SP in both).\n"
    );
    let _ = writeln!(
        md,
        "| dead time identified (true) | sine RMS, identified config (deg) | sine RMS, nominal \
         config (deg) | ratio | target | met |\n|---|---|---|---|---|---|"
    );
    let _ = writeln!(
        md,
        "| {:.1} ms ({:.1} ms) | {id:.4} | {nom:.4} | {:.1}x | dead time within 1 ms, RMS <= \
         {IDENTIFIED_RMSE_MAX_DEG}, >= {IDENTIFIED_RATIO_MIN}x better | {} |\n",
        i.dead_time_s * 1e3,
        RIG_DEAD_TIME_S * 1e3,
        nom / id,
        if identification_met(i) {
            "yes"
        } else {
            "**no**"
        }
    );
}

/// The page.
pub fn page(rows: &[Row<'_>], extras: &Extras<'_>) -> String {
    let mut md = String::new();
    let met = rows.iter().filter(|r| r.verdict.met()).count()
        + usize::from(identification_met(extras.identification));
    let _ = writeln!(
        md,
        "# Robustness of the robust SMC-SP\n\nWritten by `{}`. Every case: the default configuration \
         (the robust SMC-SP of [robust-control.md](robust-control.md)), the controller \
         assuming the paper's 0.1 s dead time, the sine 10 ± 20 deg at 1 Hz unless named, \
         5 s simulated (10 s for the drift), errors of the true angle over t >= 1 s, the \
         simulated plant changed as named and the controller left nominal. PID-SP runs with \
         the same predictor. The valve current's total variation (TV) is against the nominal \
         run's. **{met} of {} targets met.**\n",
        extras.command,
        rows.len() + 1
    );
    let mut groups: Vec<&str> = Vec::new();
    for r in rows {
        if !groups.contains(&r.scenario.group) {
            groups.push(r.scenario.group);
        }
    }
    for g in groups {
        let _ = writeln!(md, "## {g}\n");
        if g == "random rigs" {
            let _ = writeln!(
                md,
                "Seed {}: every uncertain key of `[plant]` off at once within ±25 % (J, B, \
                 beta_e, Vt, Ci, Ce, gravity_torque, Kv, Ps), R, piston_diameter, rod_diameter and \
                 rho within ±5 %, the dead time within ±10 %, and the CAN sensor's resolution \
                 (1e-4 rad, 1 kPa); the same rig on the sine and on the gait. `ehs-sim robustness \
                 --seed N` draws others.\n",
                extras.seed
            );
        }
        let mine: Vec<&Row<'_>> = rows.iter().filter(|r| r.scenario.group == g).collect();
        table(&mut md, &mine);
        if g == "push"
            && let Some((peak, rms)) = extras.push_blind
        {
            let _ = writeln!(
                md,
                "The push's targets are beyond any controller of this loop: angle and pressure \
                 both arrive 0.1 s late, so the command up to t = 2.1 s is the one of a run \
                 without the push, and the error it has then is the plant's alone: \
                 **{peak:.2} deg** at 2.1 s here, against the 0.5 deg asked. That window alone \
                 gives **{rms:.3} deg** of RMS over the evaluated 4 s, and the push's end, \
                 invisible until 2.3 s, adds about as much again. The robust SMC-SP reaches \
                 that bound and recovers within about 0.2 s of seeing the push (its push \
                 observer); the target holds at a dead time of a few milliseconds, not at 0.1 s.\n"
            );
        }
    }
    identification(&mut md, extras.identification);
    tradeoff(&mut md, extras);
    md
}

fn tradeoff(md: &mut String, extras: &Extras<'_>) {
    let _ = writeln!(
        md,
        "## The trade-off: correction bandwidth\n\nThe predictor's correction (the model's \
         error one dead time ago) is smoothed to `[controller.predictor] correction_hz`. Low: \
         sensor noise and quantisation stay out of the valve; high: a push is recovered \
         from sooner. Measured with the same cases:\n\n| correction_hz | nominal RMS (deg) | \
         noise 1e-3 rad: RMS (deg) | noise 1e-3 rad: TV vs noise-free | push RMS (deg) | \
         combined gait RMS (deg) |\n|---|---|---|---|---|---|"
    );
    for p in extras.tradeoff {
        let mark = if p.correction_hz == extras.chosen_hz {
            " **(chosen)**"
        } else {
            ""
        };
        let _ = writeln!(
            md,
            "| {}{mark} | {:.4} | {:.4} | {:.2}x | {:.4} | {:.4} |",
            p.correction_hz,
            p.nominal_rmse_deg,
            p.noise_rmse_deg,
            p.noise_tv_ratio,
            p.push_rmse_deg,
            p.combined_gait_rmse_deg
        );
    }
    let _ = writeln!(
        md,
        "\n{} Hz is the chosen point: it keeps the valve current's total variation under \
         angle noise of 1e-3 rad well inside the 3x allowed (the valve wears with it), and \
         costs little on the push, whose error is set by the dead time, not by this \
         bandwidth.\n\n![trade-off](figures/robustness_tradeoff.png)\n\n![cases](figures/robustness_cases.png)\n",
        extras.chosen_hz
    );
}
