//! The identification case of the matrix: a rig whose flow gain, supply, inertia,
//! damping, leakage and gravity are 10-25 % off and whose dead time is 7 ms off; a 20 s
//! excitation log; `identify`; the sine with the identified config against the nominal.

use std::path::Path;

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_control::ControllerKind;
use ehs_model::PlantParams;
use ehs_trajectory::TrajectorySpec;

use crate::closed_loop::DeadTimeDrift;
use crate::disturbance::Disturbance;
use crate::identify::{self, IdentifyArgs};
use crate::mismatch;
use crate::noise::NoiseSpec;
use crate::report;
use crate::study::{Plan, PlantDeadTime, RunRecord};

/// The rig.
pub const RIG: &str = "Kv=0.8,Ps=1.15,J=1.2,B=0.85,Ci=1.25,gravity_torque=0.8";
/// Its dead time, s (the model's is 0.1 s).
pub const RIG_DEAD_TIME_S: f64 = 0.107;

/// What the case measured.
#[derive(Clone, Debug)]
pub struct Identification {
    /// The identified dead time, s.
    pub dead_time_s: f64,
    /// The sine with the identified config.
    pub identified: RunRecord,
    /// The sine with the nominal config.
    pub nominal: RunRecord,
}

fn one_run(
    config: &Config,
    plant: &PlantParams,
    spec: &TrajectorySpec,
    delay_s: f64,
    duration_s: f64,
) -> Result<RunRecord> {
    let trajectory = spec.build_within(&config.reference, &config.path_limits())?;
    let no_push = Disturbance::default();
    Plan {
        config,
        true_plant: plant,
        plant_dead_time: PlantDeadTime::Fixed(RIG_DEAD_TIME_S),
        noise: NoiseSpec::default(),
        disturbance: &no_push,
        drift: DeadTimeDrift::default(),
        trajectory: trajectory.as_ref(),
        spec,
        delays_s: &[delay_s],
        controllers: &[ControllerKind::SmcSp],
        duration_s,
    }
    .execute(|_, _, _| {})
    .into_iter()
    .next()
    .context("the run did not complete")
}

/// Records the excitation on the rig, identifies it into `dir`, and runs the sine with
/// the identified and with the nominal config.
pub fn run(config: &Config, dir: &Path) -> Result<Identification> {
    let factors = mismatch::parse(RIG).map_err(anyhow::Error::msg)?;
    let rig = mismatch::apply(&config.plant, &factors).map_err(anyhow::Error::msg)?;
    let delay_s = config.plant.dead_time_s.max(super::scenario::DELAY_S);
    let mut nominal = config.clone();
    nominal.plant.dead_time_s = delay_s;
    let log = one_run(&nominal, &rig, &TrajectorySpec::Excitation, delay_s, 20.0)?;
    let log_path = dir.join("identification-log.csv");
    report::write_csv(&log_path, &log)?;
    let base = dir.join("identification-base.toml");
    std::fs::write(&base, format!("[plant]\ndead_time_s = {delay_s}\n"))
        .with_context(|| format!("cannot write {}", base.display()))?;
    let out = dir.join("identified.toml");
    identify::run(&IdentifyArgs {
        joint: None,
        input: log_path,
        config: Some(base),
        out: out.clone(),
        dead_time_min_s: None,
        dead_time_max_s: None,
        accept_worse: false,
    })?;
    let identified = Config::load(&out)?;
    let dead_time_s = identified.plant.dead_time_s;
    let sine = TrajectorySpec::Sine;
    Ok(Identification {
        dead_time_s,
        identified: one_run(&identified, &rig, &sine, dead_time_s, 5.0)?,
        nominal: one_run(&nominal, &rig, &sine, delay_s, 5.0)?,
    })
}
