//! The `[reference]` section of the configuration and its validation.

use serde::{Deserialize, Serialize};

use crate::error::{
    Invalid, angle_deg, angle_within_limit, at_least, cycle_fraction, in_open_closed, in_range,
    positive,
};
use crate::{
    CsvOptions, Excitation, ExcitationSettings, MAX_ANGLE_DEG, MAX_FREQUENCY_HZ, MIN_TRANSITION_S,
    PathLimits, TrajectorySpec,
};

/// The `[reference]` section of the configuration; angles in degrees, times in seconds.
/// Missing keys take the defaults shown in [`ReferenceParams::default`]; unknown keys are
/// rejected.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceParams {
    /// `sine`, `step`, `gait`, `excitation` or a path ending in `.csv`.
    pub trajectory: TrajectorySpec,
    /// Sine centre, deg.
    pub sine_offset_deg: f64,
    /// Sine amplitude, deg.
    pub sine_amplitude_deg: f64,
    /// Sine frequency, Hz.
    pub sine_frequency_hz: f64,
    /// Angle held before the first step.
    pub step_initial_deg: f64,
    /// One target per step.
    pub step_targets_deg: Vec<f64>,
    /// Time between step starts; the first step starts at `step_interval_s / 4`.
    pub step_interval_s: f64,
    /// Duration of each shaped (septic) transition.
    pub step_transition_s: f64,
    /// Gait cycle, s.
    pub gait_period_s: f64,
    /// Multiplies the gait amplitude about its mean.
    pub gait_scale: f64,
    /// Excitation: the angle it swings about, deg.
    pub excitation_center_deg: f64,
    /// Excitation: largest |deviation| from the centre, deg.
    pub excitation_amplitude_deg: f64,
    /// Excitation: lowest frequency (the fundamental, its period is the repeat), Hz.
    pub excitation_min_frequency_hz: f64,
    /// Excitation: highest frequency, Hz.
    pub excitation_max_frequency_hz: f64,
    /// Excitation: whole length, fades included, s.
    pub excitation_duration_s: f64,
    /// Excitation: fade-in and fade-out, each, s.
    pub excitation_fade_s: f64,
    /// CSV paths: half-width of the smoothing window, s (see [`crate::CsvPath`]).
    pub csv_smoothing_s: f64,
    /// CSV paths: slow a path that is too fast for the limits down until it fits, instead
    /// of refusing it.
    pub csv_time_scale: bool,
    /// Smooth start from the current angle (daemon), see [`TrajectorySpec::build_blended`].
    pub blend_s: f64,
    /// Where in its cycle the gait or the sine starts, a fraction of the cycle in `[0, 1)`:
    /// the trajectory at `t` is the unshifted one at `t + phase_offset * period` (a
    /// bilateral gait: left 0, right 0.5). Step, excitation and CSV paths have no cycle:
    /// a nonzero value is refused with them.
    pub phase_offset: f64,
}

impl Default for ReferenceParams {
    /// `sine`, 10 ± 20 deg at 1 Hz; steps 0 -> 20, -10, 10 deg every 2 s with 0.25 s
    /// transitions; gait period 1 s at scale 1; excitation 12.5 ± 25 deg (the middle of
    /// the default soft band -20..45 deg, 7.5 deg from either soft limit), 0.2 to 6 Hz,
    /// 44 s with 2 s fades (eight periods at full amplitude); CSV smoothing 50 ms, no time
    /// scaling; blend 1 s; no phase offset.
    fn default() -> Self {
        Self {
            trajectory: TrajectorySpec::Sine,
            sine_offset_deg: 10.0,
            sine_amplitude_deg: 20.0,
            sine_frequency_hz: 1.0,
            step_initial_deg: 0.0,
            step_targets_deg: vec![20.0, -10.0, 10.0],
            step_interval_s: 2.0,
            step_transition_s: 0.3,
            gait_period_s: 1.0,
            gait_scale: 1.0,
            excitation_center_deg: 12.5,
            excitation_amplitude_deg: 25.0,
            excitation_min_frequency_hz: 0.2,
            excitation_max_frequency_hz: 6.0,
            excitation_duration_s: 44.0,
            excitation_fade_s: 2.0,
            csv_smoothing_s: 0.05,
            csv_time_scale: false,
            blend_s: 1.0,
            phase_offset: 0.0,
        }
    }
}

impl ReferenceParams {
    /// Checks every value, whichever trajectory is selected: finite numbers, angles within
    /// ±120 deg (sine offset ± amplitude and excitation centre ± amplitude included), sine
    /// frequency in (0, 20] Hz, at least one step target, step interval > 0, transition in
    /// [1 ms, interval], gait period >= 0.05 s, gait scale in (0, 2], the excitation's
    /// ranges (and its demand when it is selected, see [`Excitation::new`]), CSV smoothing
    /// in [1 ms, 1 s], blend >= 1 ms, phase offset in [0, 1) and 0 unless the gait or the
    /// sine is selected. Reports the first offending key.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.validate_sine()?;
        self.validate_steps()?;
        at_least("gait_period_s", self.gait_period_s, 1.0 / MAX_FREQUENCY_HZ)?;
        in_open_closed("gait_scale", self.gait_scale, 2.0)?;
        self.validate_excitation()?;
        in_range(
            "csv_smoothing_s",
            self.csv_smoothing_s,
            MIN_TRANSITION_S,
            1.0,
        )?;
        at_least("blend_s", self.blend_s, MIN_TRANSITION_S)?;
        self.validate_phase_offset()
    }

    /// A fraction of a cycle, and only for a trajectory with a cycle: shifting a step
    /// sequence, the excitation (it fades in and out) or a recorded path would be another
    /// motion than the file's, so a nonzero value there is refused, not ignored.
    fn validate_phase_offset(&self) -> Result<(), Invalid> {
        let phase = cycle_fraction("phase_offset", self.phase_offset)?;
        let cyclic = matches!(self.trajectory, TrajectorySpec::Gait | TrajectorySpec::Sine);
        if phase != 0.0 && !cyclic {
            return Err(Invalid::new(
                "phase_offset",
                format!(
                    "only the gait and the sine have a cycle to shift; {} has none (set \
                     phase_offset = 0, or shift the path itself), got {phase}",
                    self.trajectory
                ),
            ));
        }
        Ok(())
    }

    /// How a CSV path is built under `limits` (the `csv_*` keys).
    pub fn csv_options(&self, limits: &PathLimits) -> CsvOptions {
        CsvOptions {
            limits: *limits,
            time_scale: self.csv_time_scale,
            smoothing_s: self.csv_smoothing_s,
        }
    }

    /// The excitation's settings in SI units (unvalidated).
    pub fn excitation_settings(&self) -> ExcitationSettings {
        ExcitationSettings {
            center_rad: self.excitation_center_deg.to_radians(),
            amplitude_rad: self.excitation_amplitude_deg.to_radians(),
            min_frequency_hz: self.excitation_min_frequency_hz,
            max_frequency_hz: self.excitation_max_frequency_hz,
            duration_s: self.excitation_duration_s,
            fade_s: self.excitation_fade_s,
        }
    }

    fn validate_sine(&self) -> Result<(), Invalid> {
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
        Ok(())
    }

    fn validate_steps(&self) -> Result<(), Invalid> {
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
        Ok(())
    }

    /// The ranges in degrees first, for messages in the config's units, then the other
    /// ranges; the demand (peak speed and acceleration, measured by building it) only when
    /// the excitation is selected.
    fn validate_excitation(&self) -> Result<(), Invalid> {
        let center = angle_deg("excitation_center_deg", self.excitation_center_deg)?;
        let amplitude = positive("excitation_amplitude_deg", self.excitation_amplitude_deg)?;
        if !angle_within_limit(center.to_radians().abs() + amplitude.to_radians()) {
            return Err(Invalid::new(
                "excitation_amplitude_deg",
                format!(
                    "center {center} ± amplitude {amplitude} deg exceeds the {MAX_ANGLE_DEG} deg limit"
                ),
            ));
        }
        let settings = self.excitation_settings();
        let checked = match self.trajectory {
            TrajectorySpec::Excitation => Excitation::new(&settings).map(drop),
            _ => settings.validate(),
        };
        checked.map_err(|e| Invalid::new(excitation_key(e.key), e.reason))
    }
}

/// The `[reference]` key of an [`ExcitationSettings`] field.
fn excitation_key(field: &'static str) -> &'static str {
    match field {
        "center_rad" => "excitation_center_deg",
        "min_frequency_hz" => "excitation_min_frequency_hz",
        "max_frequency_hz" => "excitation_max_frequency_hz",
        "duration_s" => "excitation_duration_s",
        "fade_s" => "excitation_fade_s",
        _ => "excitation_amplitude_deg",
    }
}
