//! Trajectory selection and the `[reference]` section of the configuration.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::Invalid;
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
    /// gait are built from their parameters alone.
    pub fn build_within(
        &self,
        params: &ReferenceParams,
        limits: &PathLimits,
    ) -> Result<Box<dyn Trajectory>, TrajectoryError> {
        params.validate()?;
        limits.validate()?;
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
            Self::Excitation => Box::new(excitation_within(params, limits)?),
            Self::Csv(path) => Box::new(CsvPath::load(path, &params.csv_options(limits))?),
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

/// The configured excitation, refused if it leaves the angle band of `limits`.
fn excitation_within(
    params: &ReferenceParams,
    limits: &PathLimits,
) -> Result<Excitation, TrajectoryError> {
    let excitation = Excitation::new(&params.excitation_settings())?;
    let p = excitation.peaks();
    if p.angle_min_rad < limits.angle_min_rad || p.angle_max_rad > limits.angle_max_rad {
        return Err(Invalid::new(
            "excitation_amplitude_deg",
            format!(
                "the excitation spans {:.2}..{:.2} deg, beyond the limits {:.2}..{:.2} deg",
                p.angle_min_rad.to_degrees(),
                p.angle_max_rad.to_degrees(),
                limits.angle_min_rad.to_degrees(),
                limits.angle_max_rad.to_degrees()
            ),
        )
        .into());
    }
    Ok(excitation)
}
