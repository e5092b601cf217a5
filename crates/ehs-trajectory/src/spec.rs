//! Trajectory selection and the `[reference]` section of the configuration.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::Deserialize;

use crate::{
    Blend, CsvPath, Excitation, Gait, ReferenceParams, Shape, Sine, Steps, Trajectory,
    TrajectoryError,
};

/// Which reference to run, parsed from `sine`, `step`, `gait`, `excitation` or a path
/// ending in `.csv`.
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
            Self::Excitation => Box::new(Excitation::new(&params.excitation_settings())?),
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
