//! Trajectory selection and the `[reference]` section of the configuration.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::Deserialize;

use crate::error::{Invalid, angle_deg, angle_within_limit, at_least, in_open_closed, positive};
use crate::{
    Blend, CsvPath, Gait, MAX_ANGLE_DEG, MAX_FREQUENCY_HZ, MIN_TRANSITION_S, Shape, Sine, Steps,
    Trajectory, TrajectoryError,
};

/// Which reference to run, parsed from `sine`, `step`, `gait` or a path ending in `.csv`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum TrajectorySpec {
    /// [`Sine`] from the `sine_*` parameters.
    #[default]
    Sine,
    /// [`Steps`] from the `step_*` parameters, septic transitions.
    Step,
    /// [`Gait`] from the `gait_*` parameters.
    Gait,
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
    /// The name as written in the config: `sine`, `step`, `gait` or the CSV path.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sine => f.write_str("sine"),
            Self::Step => f.write_str("step"),
            Self::Gait => f.write_str("gait"),
            Self::Csv(path) => write!(f, "{}", path.display()),
        }
    }
}

impl TryFrom<String> for TrajectorySpec {
    type Error = TrajectoryError;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl TrajectorySpec {
    /// Validates `params` and builds the selected trajectory (loading the CSV file, if any).
    pub fn build(&self, params: &ReferenceParams) -> Result<Box<dyn Trajectory>, TrajectoryError> {
        params.validate()?;
        Ok(match self {
            Self::Sine => Box::new(Sine::new(
                params.sine_offset_deg.to_radians(),
                params.sine_amplitude_deg.to_radians(),
                params.sine_frequency_hz,
            )?),
            Self::Step => Box::new(Steps::evenly_spaced(
                params.step_initial_deg.to_radians(),
                params.step_targets_deg.iter().map(|d| d.to_radians()),
                params.step_interval_s,
                params.step_transition_s,
                Shape::Septic,
            )?),
            Self::Gait => Box::new(Gait::new(params.gait_period_s, params.gait_scale)?),
            Self::Csv(path) => Box::new(CsvPath::load(path)?),
        })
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
}

/// The `[reference]` section of the configuration; angles in degrees, times in seconds.
/// Missing keys take the defaults shown in [`ReferenceParams::default`]; unknown keys are
/// rejected.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceParams {
    /// `sine`, `step`, `gait` or a path ending in `.csv`.
    pub trajectory: TrajectorySpec,
    pub sine_offset_deg: f64,
    pub sine_amplitude_deg: f64,
    pub sine_frequency_hz: f64,
    /// Angle held before the first step.
    pub step_initial_deg: f64,
    /// One target per step.
    pub step_targets_deg: Vec<f64>,
    /// Time between step starts; the first step starts at `step_interval_s / 4`.
    pub step_interval_s: f64,
    /// Duration of each shaped (septic) transition.
    pub step_transition_s: f64,
    pub gait_period_s: f64,
    /// Multiplies the gait amplitude about its mean.
    pub gait_scale: f64,
    /// Smooth start from the current angle (daemon), see [`TrajectorySpec::build_blended`].
    pub blend_s: f64,
}

impl Default for ReferenceParams {
    /// `sine`, 10 ± 20 deg at 1 Hz; steps 0 -> 20, -10, 10 deg every 2 s with 0.25 s
    /// transitions; gait period 1 s at scale 1; blend 1 s.
    fn default() -> Self {
        Self {
            trajectory: TrajectorySpec::Sine,
            sine_offset_deg: 10.0,
            sine_amplitude_deg: 20.0,
            sine_frequency_hz: 1.0,
            step_initial_deg: 0.0,
            step_targets_deg: vec![20.0, -10.0, 10.0],
            step_interval_s: 2.0,
            step_transition_s: 0.25,
            gait_period_s: 1.0,
            gait_scale: 1.0,
            blend_s: 1.0,
        }
    }
}

impl ReferenceParams {
    /// Checks every value, whichever trajectory is selected: finite numbers, angles within
    /// ±120 deg (sine offset ± amplitude included), sine frequency in (0, 20] Hz, at least
    /// one step target, step interval > 0, transition in [1 ms, interval], gait period
    /// >= 0.05 s, gait scale in (0, 2], blend >= 1 ms. Reports the first offending key.
    pub fn validate(&self) -> Result<(), Invalid> {
        let offset = angle_deg("sine_offset_deg", self.sine_offset_deg)?;
        let amplitude = at_least("sine_amplitude_deg", self.sine_amplitude_deg, 0.0)?;
        if !angle_within_limit(offset.to_radians().abs() + amplitude.to_radians()) {
            return Err(Invalid::new(
                "sine_amplitude_deg",
                format!(
                    "offset {offset} ± amplitude {amplitude} deg exceeds the {MAX_ANGLE_DEG} deg limit"
                ),
            ));
        }
        in_open_closed(
            "sine_frequency_hz",
            self.sine_frequency_hz,
            MAX_FREQUENCY_HZ,
        )?;

        angle_deg("step_initial_deg", self.step_initial_deg)?;
        if self.step_targets_deg.is_empty() {
            return Err(Invalid::new(
                "step_targets_deg",
                "must list at least one target",
            ));
        }
        for (i, &target) in self.step_targets_deg.iter().enumerate() {
            angle_deg("step_targets_deg", target)
                .map_err(|e| Invalid::new(e.key, format!("target {}: {}", i + 1, e.reason)))?;
        }
        let interval = positive("step_interval_s", self.step_interval_s)?;
        let transition = at_least(
            "step_transition_s",
            self.step_transition_s,
            MIN_TRANSITION_S,
        )?;
        if transition > interval {
            return Err(Invalid::new(
                "step_transition_s",
                format!("must be <= step_interval_s ({interval}), got {transition}"),
            ));
        }

        at_least("gait_period_s", self.gait_period_s, 1.0 / MAX_FREQUENCY_HZ)?;
        in_open_closed("gait_scale", self.gait_scale, 2.0)?;
        at_least("blend_s", self.blend_s, MIN_TRANSITION_S)?;
        Ok(())
    }
}
