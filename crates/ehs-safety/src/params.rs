//! The `[safety]` section: arming, stop ramp, monitoring bounds, black box.

use ehs_model::{Invalid, check_positive, check_range};
use serde::{Deserialize, Serialize};

/// Safety monitoring settings.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyParams {
    /// Consecutive valid sensor frames needed before `armed`.
    pub arm_valid_frames: u32,
    /// Category-1 stop: time to ramp the current to zero, s.
    pub ramp_s: f64,
    /// Trip when |delayed measured angle - delayed reference| exceeds this, deg.
    pub tracking_error_max_deg: f64,
    /// Trip when the Smith predictor's |measured - model| angle gap exceeds this, deg.
    pub divergence_max_deg: f64,
    /// Warn (no trip) when the online dead-time estimate is further than this from
    /// `[plant] dead_time_s`, s.
    pub dead_time_band_s: f64,
    /// Consecutive corrupted (bad CRC, wrong sequence, bad length) sensor frames that
    /// make feedback untrusted.
    pub corrupt_frames_max: u32,
    /// Largest plausible angle change between two sensor frames, deg (a jump beyond it
    /// is an implausible value).
    pub angle_step_max_deg: f64,
    /// Treat CAN error-passive as a category-0 fault (bus-off always is).
    pub error_passive_is_fault: bool,
    /// Periods kept in the black box written on every fault.
    pub black_box_cycles: u32,
    /// Directory for black-box files.
    pub black_box_dir: String,
}

impl Default for SafetyParams {
    fn default() -> Self {
        Self {
            arm_valid_frames: 100,
            ramp_s: 0.02,
            tracking_error_max_deg: 10.0,
            divergence_max_deg: 5.0,
            dead_time_band_s: 0.010,
            corrupt_frames_max: 3,
            angle_step_max_deg: 2.0,
            error_passive_is_fault: true,
            black_box_cycles: 1000,
            black_box_dir: "/var/lib/ehsd".into(),
        }
    }
}

impl SafetyParams {
    /// Rejects non-finite and out-of-range values.
    pub fn validate(&self) -> Result<(), Invalid> {
        if !(1..=100_000).contains(&self.arm_valid_frames) {
            return Err(Invalid::new(
                "arm_valid_frames",
                format!("must be in 1..=100000, got {}", self.arm_valid_frames),
            ));
        }
        check_range("ramp_s", self.ramp_s, 1.0e-3, 1.0)?;
        check_positive("tracking_error_max_deg", self.tracking_error_max_deg, 180.0)?;
        check_positive("divergence_max_deg", self.divergence_max_deg, 180.0)?;
        check_positive("dead_time_band_s", self.dead_time_band_s, 1.0)?;
        if !(1..=1000).contains(&self.corrupt_frames_max) {
            return Err(Invalid::new(
                "corrupt_frames_max",
                format!("must be in 1..=1000, got {}", self.corrupt_frames_max),
            ));
        }
        check_positive("angle_step_max_deg", self.angle_step_max_deg, 90.0)?;
        if !(10..=1_000_000).contains(&self.black_box_cycles) {
            return Err(Invalid::new(
                "black_box_cycles",
                format!("must be in 10..=1000000, got {}", self.black_box_cycles),
            ));
        }
        if self.black_box_dir.trim().is_empty() {
            return Err(Invalid::new("black_box_dir", "must not be empty"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_named() {
        SafetyParams::default().validate().unwrap();
        let bad = SafetyParams {
            ramp_s: f64::NAN,
            ..SafetyParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "ramp_s");
        let bad = SafetyParams {
            arm_valid_frames: 0,
            ..SafetyParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "arm_valid_frames");
    }
}
