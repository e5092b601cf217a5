//! The daemon's own configuration (`config/sim.toml`, as `ehsd --config` loads it) run by
//! the real loop on simulated time (`stepped`): its core, its simulated joint (a plant
//! file, valve faults), its trajectory or the test's.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ehs_config::Config;
use ehs_loop::core::{Command, CoreConfig, SharedTrajectory};
use ehs_loop::telemetry::{CycleRecord, StateCode};
use ehsd::supervisor::backend::sim_joint;

use super::setup::PERIOD_NS;
use super::stepped::{Action, Outcome, Stepped};

/// The repository's `config/FILE`.
pub fn config_file(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config")
        .join(file)
}

/// `config/sim.toml` with the joint's `[plant]` from `plant_file` (if any).
pub fn sim_config(plant_file: Option<&Path>) -> Config {
    let mut config = Config::load(&config_file("sim.toml")).expect("config/sim.toml");
    if let Some(path) = plant_file {
        config.sim.plant_file = path.display().to_string();
        let nominal = config.plant.clone();
        config.sim.load_plant(&nominal).expect("plant file");
    }
    config
}

/// The configured trajectory.
pub fn trajectory(config: &Config) -> SharedTrajectory {
    let t = config.reference.trajectory.build(&config.reference);
    SharedTrajectory(Arc::from(t.expect("trajectory")))
}

/// Runs `config`'s core and joint with `trajectory` for `seconds` of simulated time:
/// arm at 10 ms, start once armed.
pub fn run(config: &Config, trajectory: SharedTrajectory, seconds: f64) -> Outcome {
    let mut s = Stepped::on(
        &sim_joint(config),
        CoreConfig::from_config(config),
        trajectory,
        true,
    );
    let end_ns = (seconds * 1e9) as u64;
    s.at(10 * PERIOD_NS, Action::Command(Command::Arm))
        .at(end_ns, Action::Stop);
    let mut started = false;
    s.drive(move |now_ns, state| {
        (state == StateCode::Armed && !std::mem::replace(&mut started, true))
            .then_some((now_ns, Action::Command(Command::Start)))
    });
    s.run()
}

/// The first record that is not running (after the start): a trip.
pub fn first_trip(records: &[CycleRecord]) -> Option<&CycleRecord> {
    records
        .iter()
        .skip_while(|r| r.state != StateCode::Running)
        .find(|r| r.state != StateCode::Running)
}

/// RMS of (true angle - reference) while running, from `from_s`, deg.
pub fn rmse_deg(records: &[CycleRecord], from_s: f64) -> f64 {
    let e: Vec<f64> = records
        .iter()
        .filter(|r| r.state == StateCode::Running && r.t_s >= from_s)
        .map(|r| r.theta_true_rad - r.ref_rad)
        .collect();
    assert!(!e.is_empty(), "never running after {from_s} s");
    (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64)
        .sqrt()
        .to_degrees()
}
