//! Trajectory selection and the `[reference]` section of the configuration.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::demand::{Demand, Excess, angle_excess, blend_excess, path_excess};
use crate::limits::{BeyondLimits, PathLimit};
use crate::{
    Blend, CsvPath, Excitation, Gait, PathLimits, ReferenceParams, Shape, Sine, Steps, Trajectory,
    TrajectoryError,
};

/// Which reference to run, parsed from `sine`, `step`, `gait`, `excitation` or a path
/// ending in `.csv`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(try_from = "String", into = "String")]
pub enum TrajectorySpec {
    /// [`Sine`] from the `sine_*` parameters.
    #[default]
    Sine,
    /// [`Steps`] from the `step_*` parameters, septic transitions.
    Step,
    /// [`Gait`] from the `gait_*` parameters.
    Gait,
    /// [`Excitation`] (closed-loop identification) from the `excitation_*` parameters.
    Excitation,
    /// [`CsvPath`] loaded from this file (relative to the working directory unless the
    /// caller has resolved it).
    Csv(PathBuf),
}

impl FromStr for TrajectorySpec {
    type Err = TrajectoryError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sine" => Ok(Self::Sine),
            "step" => Ok(Self::Step),
            "gait" => Ok(Self::Gait),
            "excitation" => Ok(Self::Excitation),
            _ if Path::new(s)
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("csv")) =>
            {
                Ok(Self::Csv(PathBuf::from(s)))
            }
            _ => Err(TrajectoryError::UnknownTrajectory(s.to_owned())),
        }
    }
}

impl std::fmt::Display for TrajectorySpec {
    /// The name as written in the config: `sine`, `step`, `gait`, `excitation` or the CSV
    /// path.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sine => f.write_str("sine"),
            Self::Step => f.write_str("step"),
            Self::Gait => f.write_str("gait"),
            Self::Excitation => f.write_str("excitation"),
            Self::Csv(path) => write!(f, "{}", path.display()),
        }
    }
}

impl From<TrajectorySpec> for String {
    fn from(spec: TrajectorySpec) -> Self {
        spec.to_string()
    }
}

impl TryFrom<String> for TrajectorySpec {
    type Error = TrajectoryError;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl TrajectorySpec {
    /// [`Self::build_within`] the crate's own envelope, [`PathLimits::default`].
    pub fn build(&self, params: &ReferenceParams) -> Result<Box<dyn Trajectory>, TrajectoryError> {
        self.build_within(params, &PathLimits::default())
    }

    /// Validates `params` and builds the selected trajectory under `limits` (usually the
    /// configured `[limits]`): a CSV file is read and checked against all of them (see
    /// [`CsvPath`]; `csv_time_scale` slows it down to the speed and acceleration limits
    /// instead), and the excitation must stay within their angle band. Sine, steps and
    /// gait are built from their parameters alone (for simulations of them:
    /// [`Self::build_checked`] holds them to the limits too).
    pub fn build_within(
        &self,
        params: &ReferenceParams,
        limits: &PathLimits,
    ) -> Result<Box<dyn Trajectory>, TrajectoryError> {
        let (trajectory, demand) = self.construct(params, limits)?;
        if *self == Self::Excitation {
            let p = &demand.peaks;
            if let Some(e) = angle_excess(p.angle_min_rad, p.angle_max_rad, limits) {
                return Err(self.refusal(params, e, limits).into());
            }
        }
        Ok(trajectory)
    }

    /// What a joint may run: [`Self::build_within`], and refused if any trajectory leaves
    /// the angle band of `limits` or exceeds their speed or acceleration anywhere, or if
    /// the [`Blend`] into it over `params.blend_s` from some angle in the band would
    /// (ehsd starts every run with that blend from the measured angle, which must be
    /// inside the band; the blend's angle stays between that angle and the trajectory's).
    /// A built-in trajectory is refused with [`TrajectoryError::BeyondLimits`], naming the
    /// `[reference]` key to change (`blend_s` for the blend) and the figure: sine and steps
    /// from their closed forms, the rest from a scan with what can hide between its
    /// samples added (`docs/trajectories.md`).
    pub fn build_checked(
        &self,
        params: &ReferenceParams,
        limits: &PathLimits,
    ) -> Result<Box<dyn Trajectory>, TrajectoryError> {
        let (trajectory, demand) = self.construct(params, limits)?;
        self.check(params, &demand, limits)?;
        if let Some((from_rad, excess)) =
            blend_excess(trajectory.as_ref(), &demand, params.blend_s, limits)
        {
            let what = format!(
                "the blend from {:.2} deg into {}",
                from_rad.to_degrees(),
                self.described()
            );
            return Err(excess.named("blend_s", what).into());
        }
        Ok(trajectory)
    }

    /// [`Self::build`], started smoothly from the joint's current angle `from_rad` over
    /// `params.blend_s` (see [`Blend`]).
    pub fn build_blended(
        &self,
        params: &ReferenceParams,
        from_rad: f64,
    ) -> Result<Box<dyn Trajectory>, TrajectoryError> {
        let inner = self.build(params)?;
        Ok(Box::new(Blend::new(from_rad, params.blend_s, inner)?))
    }

    /// The trajectory and what it demands; a CSV file is checked against `limits`.
    fn construct(
        &self,
        params: &ReferenceParams,
        limits: &PathLimits,
    ) -> Result<(Box<dyn Trajectory>, Demand), TrajectoryError> {
        params.validate()?;
        limits.validate()?;
        fn boxed<T: Trajectory + 'static>(t: T, demand: Demand) -> (Box<dyn Trajectory>, Demand) {
            (Box::new(t), demand)
        }
        Ok(match self {
            Self::Sine => {
                let sine = Sine::new(
                    params.sine_offset_deg.to_radians(),
                    params.sine_amplitude_deg.to_radians(),
                    params.sine_frequency_hz,
                )?
                .with_phase(params.phase_offset)?;
                let demand = sine.demand();
                boxed(sine, demand)
            }
            Self::Step => {
                let steps = Steps::evenly_spaced(
                    params.step_initial_deg.to_radians(),
                    params.step_targets_deg.iter().map(|d| d.to_radians()),
                    params.step_interval_s,
                    params.step_transition_s,
                    Shape::Septic,
                )?;
                let demand = steps.demand();
                boxed(steps, demand)
            }
            Self::Gait => {
                let gait = Gait::new(params.gait_period_s, params.gait_scale)?
                    .with_phase(params.phase_offset)?;
                let demand = gait.demand(limits);
                boxed(gait, demand)
            }
            Self::Excitation => {
                let excitation = Excitation::new(&params.excitation_settings())?;
                let demand = excitation.demand();
                boxed(excitation, demand)
            }
            Self::Csv(path) => {
                let csv = CsvPath::load(path, &params.csv_options(limits))?;
                let demand = csv.demand();
                boxed(csv, demand)
            }
        })
    }

    /// Refuses a built-in trajectory whose `demand` exceeds `limits` ([`Self::refusal`]);
    /// a CSV file was checked as it was built.
    fn check(
        &self,
        params: &ReferenceParams,
        demand: &Demand,
        limits: &PathLimits,
    ) -> Result<(), BeyondLimits> {
        if *self == Self::Step {
            let outside = |deg: f64| angle_excess(deg.to_radians(), deg.to_radians(), limits);
            if let Some(e) = outside(params.step_initial_deg) {
                return Err(e.named("step_initial_deg", "the initial angle"));
            }
            for (i, &target) in params.step_targets_deg.iter().enumerate() {
                if let Some(e) = outside(target) {
                    return Err(e.named("step_targets_deg", format!("step target {}", i + 1)));
                }
            }
        }
        match (self, path_excess(&demand.peaks, limits)) {
            (Self::Csv(_), _) | (_, None) => Ok(()),
            (_, Some(excess)) => Err(self.refusal(params, excess, limits)),
        }
    }

    /// The refusal of `excess`, naming the key to change: for an angle the amplitude's
    /// (the offset's or centre's when that alone is outside the band, the gait's scale),
    /// for a speed or acceleration the key that sets the pace.
    fn refusal(
        &self,
        params: &ReferenceParams,
        excess: Excess,
        limits: &PathLimits,
    ) -> BeyondLimits {
        let outside = |deg: f64| angle_excess(deg.to_radians(), deg.to_radians(), limits).is_some();
        let angle = matches!(excess.limit(), PathLimit::AngleMin | PathLimit::AngleMax);
        let key = match self {
            Self::Sine if angle && outside(params.sine_offset_deg) => "sine_offset_deg",
            Self::Sine if angle => "sine_amplitude_deg",
            Self::Sine => "sine_frequency_hz",
            Self::Step if angle => "step_targets_deg",
            Self::Step => "step_transition_s",
            Self::Gait if angle => "gait_scale",
            Self::Gait => "gait_period_s",
            Self::Excitation if angle && outside(params.excitation_center_deg) => {
                "excitation_center_deg"
            }
            Self::Excitation => "excitation_amplitude_deg",
            Self::Csv(_) => "trajectory",
        };
        excess.named(key, self.described())
    }

    /// `the sine`, `the step sequence`, `the gait`, `the excitation`, `the path of FILE`.
    fn described(&self) -> String {
        match self {
            Self::Csv(path) => format!("the path of {}", path.display()),
            Self::Step => "the step sequence".to_owned(),
            _ => format!("the {self}"),
        }
    }
}
