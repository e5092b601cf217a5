//! The runs behind the paper's figures and the mismatch study.

use anyhow::Result;
use ehs_config::Config;
use ehs_control::ControllerKind;
use ehs_model::PlantParams;
use ehs_trajectory::TrajectorySpec;

use crate::closed_loop::DeadTimeDrift;
use crate::disturbance::Disturbance;
use crate::mismatch;
use crate::noise::NoiseSpec;
use crate::study::{Plan, PlantDeadTime, RunRecord};

/// The mismatch of the robustness study (the simulated plant only).
pub const MISMATCH: &str = "beta_e=0.7,J=1.2,Ci=3,Ce=3,gravity_torque=1.2,B=1.5";
/// Simulated time of each run, s.
pub const DURATION_S: f64 = 8.0;
/// The dead times of the paper.
pub const DELAYS_S: [f64; 3] = [0.0, 0.05, 0.1];

/// The paper's controller: the fixed nominal model, the plain Smith predictor.
pub fn paper_config() -> Config {
    let mut c = Config::default();
    c.controller.adaptation.enabled = false;
    c.controller.predictor.correction_hz = 0.0;
    c.controller.predictor.anchor_hz = 0.0;
    // The paper's step: 30 deg in 0.25 s (62.9 rad/s^2, more than ehsd lets a path
    // demand by default; its default transition is 0.3 s).
    c.reference.step_transition_s = 0.25;
    c
}

/// Every run of the page.
pub struct Experiments {
    /// Sine, SMC and the paper's SMC-SP, every dead time.
    pub sine: Vec<RunRecord>,
    /// Steps, the same.
    pub step: Vec<RunRecord>,
    /// Sine on the mismatched plant, the paper's SMC-SP, 0.05 and 0.1 s.
    pub paper_mismatched: Vec<RunRecord>,
    /// The same with this project's robust SMC-SP (the default configuration).
    pub robust_mismatched: Vec<RunRecord>,
}

impl Experiments {
    /// Runs them all.
    pub fn run(progress: &(dyn Fn(usize, usize, &RunRecord) + Sync)) -> Result<Self> {
        let paper = paper_config();
        let both = [ControllerKind::Smc, ControllerKind::SmcSp];
        let sp = [ControllerKind::SmcSp];
        let mismatched = mismatch::apply(
            &paper.plant,
            &mismatch::parse(MISMATCH).map_err(anyhow::Error::msg)?,
        )
        .map_err(anyhow::Error::msg)?;
        let sine = TrajectorySpec::Sine;
        Ok(Self {
            sine: study(&paper, &paper.plant, &sine, &DELAYS_S, &both, progress)?,
            step: study(
                &paper,
                &paper.plant,
                &TrajectorySpec::Step,
                &DELAYS_S,
                &both,
                progress,
            )?,
            paper_mismatched: study(&paper, &mismatched, &sine, &DELAYS_S[1..], &sp, progress)?,
            robust_mismatched: study(
                &Config::default(),
                &mismatched,
                &sine,
                &DELAYS_S[1..],
                &sp,
                progress,
            )?,
        })
    }
}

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
        drift: DeadTimeDrift::default(),
        trajectory: trajectory.as_ref(),
        spec,
        delays_s: delays,
        controllers,
        duration_s: DURATION_S.max(trajectory.nominal_duration_s()),
    };
    Ok(plan.execute(progress))
}
