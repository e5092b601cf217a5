//! One case of the robustness matrix: what differs from the nominal run, and what the
//! robust SMC-SP must achieve there.

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_control::ControllerKind;
use ehs_model::PlantParams;
use ehs_trajectory::TrajectorySpec;

use crate::closed_loop::DeadTimeDrift;
use crate::disturbance::Disturbance;
use crate::mismatch;
use crate::noise::NoiseSpec;
use crate::study::{Plan, PlantDeadTime, RunRecord};

/// The controller's assumed dead time in every case, s (the paper's).
pub const DELAY_S: f64 = 0.1;

/// What a case must achieve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Target {
    /// Largest RMS error of the robust SMC-SP, deg.
    pub rmse_max_deg: Option<f64>,
    /// Largest peak error, deg.
    pub peak_max_deg: Option<f64>,
    /// Largest total variation of the current relative to the reference case's.
    pub tv_ratio_max: Option<f64>,
    /// The reference case for `tv_ratio_max` (its name).
    pub tv_reference: Option<&'static str>,
    /// Must beat PID-SP's RMS error.
    pub beats_pid: bool,
}

/// One case.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Short name, unique in the matrix.
    pub name: String,
    /// Which target of the issue it checks (a table heading).
    pub group: &'static str,
    /// `--mismatch`-style factors on the simulated plant.
    pub mismatch: String,
    /// Other changes to the simulated plant.
    pub plant_edit: fn(&mut PlantParams),
    /// Trajectory.
    pub trajectory: TrajectorySpec,
    /// Measurement noise.
    pub noise: NoiseSpec,
    /// Pushes, as `--disturbance` arguments.
    pub disturbance: Vec<String>,
    /// Dead-time drift.
    pub drift: DeadTimeDrift,
    /// Simulated time, s.
    pub duration_s: f64,
    /// What it must achieve.
    pub target: Target,
}

/// Leaves the plant as it is.
pub fn unchanged(_: &mut PlantParams) {}

impl Scenario {
    /// A sine case with the `mismatch` factors and `target`.
    pub fn sine(name: &str, group: &'static str, mismatch: &str, target: Target) -> Self {
        Self {
            name: name.to_owned(),
            group,
            mismatch: mismatch.to_owned(),
            plant_edit: unchanged,
            trajectory: TrajectorySpec::Sine,
            noise: NoiseSpec::default(),
            disturbance: Vec::new(),
            drift: DeadTimeDrift::default(),
            duration_s: 5.0,
            target,
        }
    }

    /// Runs the robust SMC-SP and PID-SP of `config` on this case; the paper's SMC-SP
    /// too if `paper` is given (for the figures).
    pub fn run(&self, config: &Config, paper: Option<&Config>) -> Result<Outcome> {
        let factors = mismatch::parse(&self.mismatch).map_err(anyhow::Error::msg)?;
        let mut plant = mismatch::apply(&config.plant, &factors).map_err(anyhow::Error::msg)?;
        (self.plant_edit)(&mut plant);
        let disturbance = Disturbance::from_args(&self.disturbance)?;
        let trajectory = self
            .trajectory
            .build_within(&config.reference, &config.path_limits())
            .with_context(|| format!("{}: trajectory", self.name))?;
        let plan = |config: &'_ Config, controllers: &'_ [ControllerKind]| {
            Plan {
                config,
                true_plant: &plant,
                plant_dead_time: PlantDeadTime::Delay {
                    factor: mismatch::dead_time_factor(&factors),
                },
                noise: self.noise,
                disturbance: &disturbance,
                drift: self.drift,
                trajectory: trajectory.as_ref(),
                spec: &self.trajectory,
                delays_s: &[DELAY_S],
                controllers,
                duration_s: self.duration_s,
            }
            .execute(|_, _, _| {})
        };
        let mut runs = plan(config, &[ControllerKind::SmcSp, ControllerKind::PidSp]).into_iter();
        let (Some(robust), Some(pid)) = (runs.next(), runs.next()) else {
            anyhow::bail!("{}: the runs did not complete", self.name);
        };
        let paper = paper.and_then(|p| plan(p, &[ControllerKind::SmcSp]).into_iter().next());
        Ok(Outcome { robust, pid, paper })
    }
}

/// The runs of one case.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The robust SMC-SP (the default configuration).
    pub robust: RunRecord,
    /// PID-SP with the same predictor.
    pub pid: RunRecord,
    /// The paper's SMC-SP, where asked for.
    pub paper: Option<RunRecord>,
}
