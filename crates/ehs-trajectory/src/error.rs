//! Error types and the range checks shared by constructors and config validation.

use thiserror::Error;

use crate::{BeyondLimits, MAX_ANGLE_DEG, MAX_ANGLE_RAD};

/// A parameter outside its valid range (the workspace's one validation error). `key`
/// names the parameter: the config key for [`crate::ReferenceParams::validate`], the
/// argument name for constructors.
pub use ehs_invalid::Invalid;

/// Why a trajectory could not be built.
#[derive(Debug, Error)]
pub enum TrajectoryError {
    /// A constructor argument or config value is out of range.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// A built-in trajectory, or the blend into a trajectory, demands more than the
    /// caller's [`crate::PathLimits`] allow.
    #[error(transparent)]
    BeyondLimits(#[from] BeyondLimits),
    /// Step number `step` (1-based) starts before the previous transition has finished.
    #[error(
        "step {step} at {start_s} s starts before the previous transition ends at {previous_end_s} s"
    )]
    StepsOverlap {
        /// The step's number, 1-based.
        step: usize,
        /// When it starts, s.
        start_s: f64,
        /// When the previous transition ends, s.
        previous_end_s: f64,
    },
    /// A trajectory file could not be read.
    #[error("{file}: {error}")]
    Io {
        /// The file's path.
        file: String,
        /// What the system said.
        error: std::io::Error,
    },
    /// A CSV line is malformed or out of range (`line` is 1-based).
    #[error("{file}:{line}: {reason}")]
    CsvLine {
        /// The file's path.
        file: String,
        /// The line, 1-based.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A CSV file is unusable as a whole (for example too few rows).
    #[error("{file}: {reason}")]
    CsvFile {
        /// The file's path.
        file: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The trajectory name is none of `sine`, `step`, `gait`, `excitation` or a `.csv` path.
    #[error(
        "unknown trajectory `{0}`: expected sine, step, gait, excitation or a path ending in .csv"
    )]
    UnknownTrajectory(String),
}

/// `value` if finite.
pub(crate) fn finite(key: &'static str, value: f64) -> Result<f64, Invalid> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Invalid::new(key, format!("must be finite, got {value}")))
    }
}

/// `value` if finite and `>= min`.
pub(crate) fn at_least(key: &'static str, value: f64, min: f64) -> Result<f64, Invalid> {
    if finite(key, value)? >= min {
        Ok(value)
    } else {
        Err(Invalid::new(key, format!("must be >= {min}, got {value}")))
    }
}

/// `value` if finite and `> 0`.
pub(crate) fn positive(key: &'static str, value: f64) -> Result<f64, Invalid> {
    if finite(key, value)? > 0.0 {
        Ok(value)
    } else {
        Err(Invalid::new(key, format!("must be > 0, got {value}")))
    }
}

/// `value` if finite and in `(0, max]`.
pub(crate) fn in_open_closed(key: &'static str, value: f64, max: f64) -> Result<f64, Invalid> {
    if positive(key, value)? <= max {
        Ok(value)
    } else {
        Err(Invalid::new(
            key,
            format!("must be in (0, {max}], got {value}"),
        ))
    }
}

/// `value` if finite and in `[min, max]`.
pub(crate) fn in_range(key: &'static str, value: f64, min: f64, max: f64) -> Result<f64, Invalid> {
    if at_least(key, value, min)? <= max {
        Ok(value)
    } else {
        Err(Invalid::new(key, format!("must be <= {max}, got {value}")))
    }
}

/// `value` if finite and in `[0, 1)`: a fraction of a cycle.
pub(crate) fn cycle_fraction(key: &'static str, value: f64) -> Result<f64, Invalid> {
    if (0.0..1.0).contains(&finite(key, value)?) {
        Ok(value)
    } else {
        Err(Invalid::new(
            key,
            format!("must be in [0, 1) (a fraction of the cycle), got {value}"),
        ))
    }
}

/// Whether `|angle_rad|` is within the ±120 deg limit.
pub(crate) fn angle_within_limit(angle_rad: f64) -> bool {
    angle_rad.abs() <= MAX_ANGLE_RAD
}

/// `value` (rad) if finite and within ±120 deg.
pub(crate) fn angle_rad(key: &'static str, value: f64) -> Result<f64, Invalid> {
    if angle_within_limit(finite(key, value)?) {
        Ok(value)
    } else {
        Err(Invalid::new(
            key,
            format!("must be within ±{MAX_ANGLE_RAD:.4} rad ({MAX_ANGLE_DEG} deg), got {value}"),
        ))
    }
}

/// `value` (deg) if finite and within ±120 deg; the limit is checked in radians, exactly as
/// the constructors check the converted value.
pub(crate) fn angle_deg(key: &'static str, value: f64) -> Result<f64, Invalid> {
    if angle_within_limit(finite(key, value)?.to_radians()) {
        Ok(value)
    } else {
        Err(Invalid::new(
            key,
            format!("must be within ±{MAX_ANGLE_DEG} deg, got {value}"),
        ))
    }
}
