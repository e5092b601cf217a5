//! `ehs-sim paper`: the paper's experiments (Figs. 4-9) on the simulated plant, and the
//! paper's SMC-SP against this project's robust one under model mismatch, as figures
//! and a markdown results page.

mod experiments;
mod figures;
mod markdown;

use std::path::Path;

use anyhow::{Context, Result};

use crate::study::RunRecord;

pub use experiments::{MISMATCH, paper_config};

/// Runs the experiments and writes `out/results.md` and `out/figures/`.
pub fn generate(out: &Path, progress: &(dyn Fn(usize, usize, &RunRecord) + Sync)) -> Result<()> {
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let runs = experiments::Experiments::run(progress)?;
    figures::draw(&runs, &dir)?;
    let path = out.join("results.md");
    std::fs::write(&path, markdown::page(&runs))
        .with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("ehs-sim: wrote {} and {}", path.display(), dir.display());
    Ok(())
}
