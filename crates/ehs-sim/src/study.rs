//! Sets of runs: every combination of controller and dead time for one trajectory.

use std::sync::atomic::{AtomicUsize, Ordering};

use ehs_config::Config;
use ehs_control::ControllerKind;
use ehs_model::PlantParams;
use ehs_trajectory::{Trajectory, TrajectorySpec};

use crate::closed_loop::{Case, DeadTimeDrift, Sample, run};
use crate::disturbance::Disturbance;
use crate::metrics::{self, Bounds, Metrics};
use crate::noise::NoiseSpec;

/// One finished run.
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// Controller name.
    pub controller: ControllerKind,
    /// Trajectory name (`sine`, `step`, `gait` or the CSV file's stem).
    pub trajectory: String,
    /// Dead time, s.
    pub delay_s: f64,
    /// The recorded periods.
    pub samples: Vec<Sample>,
    /// Its figures of merit.
    pub metrics: Metrics,
}

impl RunRecord {
    /// A file-name-safe label, e.g. `smc-sp_sine_d0.100`.
    pub fn label(&self) -> String {
        format!(
            "{}_{}_d{:.3}",
            self.controller.name(),
            self.trajectory,
            self.delay_s
        )
    }
}

/// A name for the trajectory in results.
pub fn trajectory_name(spec: &TrajectorySpec) -> String {
    match spec {
        TrajectorySpec::Sine => "sine".into(),
        TrajectorySpec::Step => "step".into(),
        TrajectorySpec::Gait => "gait".into(),
        TrajectorySpec::Excitation => "excitation".into(),
        TrajectorySpec::Csv(p) => p
            .file_stem()
            .map_or_else(|| "csv".into(), |s| s.to_string_lossy().into_owned()),
    }
}

/// Where the simulated plant's dead time comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlantDeadTime {
    /// Each run's `--delays` value (the controller's too) times this factor.
    Delay {
        /// `--mismatch dead_time_s=FACTOR` (1: none).
        factor: f64,
    },
    /// This value, whatever the controller assumes (`--plant FILE`), s.
    Fixed(f64),
}

impl PlantDeadTime {
    /// The simulated plant's dead time when the controller assumes `delay_s`, s.
    pub fn for_delay(self, delay_s: f64) -> f64 {
        match self {
            Self::Delay { factor } => delay_s * factor,
            Self::Fixed(s) => s,
        }
    }
}

/// What to run.
pub struct Plan<'a> {
    /// Nominal configuration (the controller's model and gains).
    pub config: &'a Config,
    /// The simulated plant (nominal, from a file, and/or mismatched); its dead time is
    /// set per run from `plant_dead_time`.
    pub true_plant: &'a PlantParams,
    /// The simulated plant's dead time.
    pub plant_dead_time: PlantDeadTime,
    /// Measurement noise.
    pub noise: NoiseSpec,
    /// External torque on the joint.
    pub disturbance: &'a Disturbance,
    /// Drift of the simulated plant's dead time.
    pub drift: DeadTimeDrift,
    /// The trajectory and its spec.
    pub trajectory: &'a dyn Trajectory,
    /// Its spec (for naming and step figures).
    pub spec: &'a TrajectorySpec,
    /// Dead times, s.
    pub delays_s: &'a [f64],
    /// Controllers.
    pub controllers: &'a [ControllerKind],
    /// Simulated time per run, s.
    pub duration_s: f64,
}

impl Plan<'_> {
    /// The number of runs.
    pub fn len(&self) -> usize {
        self.delays_s.len() * self.controllers.len()
    }

    /// True if there is nothing to run.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Runs every combination (in parallel on the available cores); `progress` is called
    /// as each run finishes with (runs done, total, the run).
    pub fn execute(&self, progress: impl Fn(usize, usize, &RunRecord) + Sync) -> Vec<RunRecord> {
        let jobs: Vec<(ControllerKind, f64)> = self
            .delays_s
            .iter()
            .flat_map(|&d| self.controllers.iter().map(move |&c| (c, d)))
            .collect();
        let total = jobs.len();
        let next = AtomicUsize::new(0);
        let done = AtomicUsize::new(0);
        let workers = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(total.max(1));
        let mut finished: Vec<(usize, RunRecord)> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..workers)
                .map(|_| {
                    scope.spawn(|| {
                        let mut mine = Vec::new();
                        loop {
                            let i = next.fetch_add(1, Ordering::Relaxed);
                            let Some(&(kind, delay)) = jobs.get(i) else {
                                break;
                            };
                            let record = self.run_one(kind, delay);
                            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total, &record);
                            mine.push((i, record));
                        }
                        mine
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap_or_default())
                .collect()
        });
        finished.sort_by_key(|(i, _)| *i);
        finished.into_iter().map(|(_, r)| r).collect()
    }

    /// One run: `kind` at dead time `delay_s`.
    pub fn run_one(&self, kind: ControllerKind, delay_s: f64) -> RunRecord {
        let plant = PlantParams {
            dead_time_s: self.plant_dead_time.for_delay(delay_s),
            ..self.true_plant.clone()
        };
        let nominal = PlantParams {
            dead_time_s: delay_s,
            ..self.config.plant.clone()
        };
        let mut controller = self.config.controller.clone();
        controller.kind = kind;
        let case = Case {
            plant,
            nominal,
            controller,
            trajectory: self.trajectory,
            duration_s: self.duration_s,
            noise: self.noise,
            disturbance: self.disturbance,
            drift: self.drift,
        };
        let mut samples =
            Vec::with_capacity((self.duration_s / case.controller.period_s) as usize + 1);
        let outcome = run(&case, |s| samples.push(*s));
        let is_step = matches!(self.spec, TrajectorySpec::Step);
        let bounds = Bounds {
            current_limit_a: case.plant.current_limit,
            tracking_error_max_deg: self.config.safety.tracking_error_max_deg,
        };
        let metrics = metrics::compute(&samples, outcome, bounds, is_step);
        RunRecord {
            controller: kind,
            trajectory: trajectory_name(self.spec),
            delay_s,
            samples,
            metrics,
        }
    }
}
