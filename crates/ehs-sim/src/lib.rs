//! The offline simulator behind `ehs-sim`: closed-loop runs of the controllers against
//! the nonlinear plant with output dead time, their metrics, parameter mismatch, and the
//! reports (CSV, JSON, plots).

pub mod closed_loop;
pub mod compare;
pub mod disturbance;
pub mod identify;
pub mod metrics;
pub mod mismatch;
pub mod noise;
pub mod paper;
pub mod progress;
pub mod replay;
pub mod report;
pub mod robustness;
pub mod study;

/// The configuration at `path`, or the built-in defaults (as `config/ehsd.toml`).
pub fn load_config(path: Option<&std::path::Path>) -> anyhow::Result<ehs_config::Config> {
    match path {
        Some(p) => Ok(ehs_config::Config::load(p)?),
        None => Ok(ehs_config::Config::default()),
    }
}
