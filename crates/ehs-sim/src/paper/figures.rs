//! The page's figures: which runs each shows, as a table.

use std::path::Path;

use anyhow::Result;
use ehs_control::ControllerKind::{self, Smc, SmcSp};

use super::experiments::Experiments;
use crate::report::{self, Figure};
use crate::study::RunRecord;

/// Which runs of the experiments a figure takes.
#[derive(Clone, Copy)]
enum Source {
    Sine,
    Step,
}

/// How a figure labels its lines.
#[derive(Clone, Copy)]
enum Label {
    Controller,
    ControllerAndDelay,
}

/// One figure of the paper.
struct Spec {
    file: &'static str,
    title: &'static str,
    figure: Figure,
    source: Source,
    label: Label,
    runs: &'static [(ControllerKind, f64)],
}

const PAPER: &[Spec] = &[
    Spec {
        file: "fig4_sine_delay_0.1",
        title: "Fig. 4: sine, dead time 0.1 s",
        figure: Figure::Angle,
        source: Source::Sine,
        label: Label::Controller,
        runs: &[(Smc, 0.1), (SmcSp, 0.1)],
    },
    Spec {
        file: "fig5_sine_delay_0.05",
        title: "Fig. 5: sine, dead time 0.05 s",
        figure: Figure::Angle,
        source: Source::Sine,
        label: Label::Controller,
        runs: &[(Smc, 0.05), (SmcSp, 0.05)],
    },
    Spec {
        file: "fig6_sine_error",
        title: "Fig. 6: sine",
        figure: Figure::Error,
        source: Source::Sine,
        label: Label::ControllerAndDelay,
        runs: &[(Smc, 0.05), (Smc, 0.1), (SmcSp, 0.05), (SmcSp, 0.1)],
    },
    Spec {
        file: "fig6b_sine_error_smc_sp",
        title: "Fig. 6 (detail): sine, SMC-SP",
        figure: Figure::Error,
        source: Source::Sine,
        label: Label::ControllerAndDelay,
        runs: &[(SmcSp, 0.0), (SmcSp, 0.05), (SmcSp, 0.1)],
    },
    Spec {
        file: "fig7_step_smc",
        title: "Fig. 7: steps, SMC",
        figure: Figure::Angle,
        source: Source::Step,
        label: Label::ControllerAndDelay,
        runs: &[(Smc, 0.0), (Smc, 0.05), (Smc, 0.1)],
    },
    Spec {
        file: "fig8_step_smc_sp",
        title: "Fig. 8: steps, SMC-SP",
        figure: Figure::Angle,
        source: Source::Step,
        label: Label::ControllerAndDelay,
        runs: &[(SmcSp, 0.0), (SmcSp, 0.05), (SmcSp, 0.1)],
    },
    Spec {
        file: "fig9_control_signal",
        title: "Fig. 9: control signal, steps, dead time 0.1 s",
        figure: Figure::Current,
        source: Source::Step,
        label: Label::Controller,
        runs: &[(Smc, 0.1), (SmcSp, 0.1)],
    },
];

/// Draws every figure into `dir`.
pub fn draw(runs: &Experiments, dir: &Path) -> Result<()> {
    for spec in PAPER {
        let pool = match spec.source {
            Source::Sine => &runs.sine,
            Source::Step => &runs.step,
        };
        let chosen: Vec<&RunRecord> = spec
            .runs
            .iter()
            .filter_map(|&(k, d)| pool.iter().find(|r| r.controller == k && r.delay_s == d))
            .collect();
        let label = |r: &RunRecord| match spec.label {
            Label::Controller => r.controller.name().to_owned(),
            Label::ControllerAndDelay => format!("{} {} s", r.controller.name(), r.delay_s),
        };
        report::plot(
            &chosen,
            spec.title,
            spec.figure,
            label,
            &dir.join(spec.file),
        )?;
    }
    let mut mismatched: Vec<RunRecord> = Vec::new();
    for (set, tag) in [
        (&runs.paper_mismatched, "paper's SMC-SP"),
        (&runs.robust_mismatched, "robust SMC-SP"),
    ] {
        mismatched.extend(set.iter().cloned().map(|mut r| {
            r.trajectory = tag.to_owned();
            r
        }));
    }
    report::plot(
        &mismatched.iter().collect::<Vec<_>>(),
        "Mismatched plant: the paper's SMC-SP and the robust one",
        Figure::Error,
        |r| format!("{} {} s", r.trajectory, r.delay_s),
        &dir.join("fig10_mismatch_error"),
    )
}
