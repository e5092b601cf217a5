//! Seeded random rigs nobody tuned for: every uncertain key of `[plant]` off at once
//! (within +-25 %, the machined geometry and the oil within +-5 %), a dead time up to
//! 10 ms off, and the CAN sensor's resolution.

use ehs_trajectory::TrajectorySpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::matrix::with_can_resolution;
use super::scenario::{Scenario, Target};

/// Keys known to +-25 % on a rig.
const UNCERTAIN: [&str; 9] = [
    "J",
    "B",
    "beta_e",
    "Vt",
    "Ci",
    "Ce",
    "gravity_torque",
    "Kv",
    "Ps",
];
/// Keys known to +-5 % (machined, or the oil).
const MACHINED: [&str; 4] = ["R", "piston_diameter", "rod_diameter", "rho"];

/// `count` random rigs from `seed`, each on the sine and on the gait.
pub fn rigs(seed: u64, count: usize) -> Vec<Scenario> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(2 * count);
    for i in 0..count {
        let mut factors: Vec<String> = Vec::new();
        for k in UNCERTAIN {
            factors.push(format!("{k}={:.3}", rng.random_range(0.75..=1.25)));
        }
        for k in MACHINED {
            factors.push(format!("{k}={:.3}", rng.random_range(0.95..=1.05)));
        }
        factors.push(format!("dead_time_s={:.3}", rng.random_range(0.9..=1.1)));
        let mismatch = factors.join(",");
        let target = Target {
            rmse_max_deg: Some(0.25),
            beats_pid: true,
            ..Target::default()
        };
        for (trajectory, tag) in [
            (TrajectorySpec::Sine, "sine"),
            (TrajectorySpec::Gait, "gait"),
        ] {
            out.push(Scenario {
                trajectory,
                plant_edit: with_can_resolution,
                ..Scenario::sine(
                    &format!("rig {} ({tag})", i + 1),
                    "random rigs",
                    &mismatch,
                    target,
                )
            });
        }
    }
    out
}
