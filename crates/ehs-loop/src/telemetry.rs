//! The fixed-size record the control thread pushes every period into a wait-free ring
//! for the supervisor (logs, histograms, CSV, black box).

use serde::Serialize;

use crate::estimates::EstimateRecord;

/// The joint's safety state as the daemon reports it: in JSON and the CSV by its serde
/// name (`disabled` .. `e-stopped`), in atomics and streams by its numeric [`code`]
/// (the order of `ehs_safety::State`). The one state type of the daemon's outputs.
///
/// [`code`]: StateCode::code
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
#[repr(u8)]
pub enum StateCode {
    /// De-energised, waiting for arm.
    #[default]
    Disabled = 0,
    /// Counting valid sensor frames.
    Arming = 1,
    /// Ready to start.
    Armed = 2,
    /// Closed-loop control.
    Running = 3,
    /// Holding at a soft limit.
    Holding = 4,
    /// Category-1 ramp.
    Stopping = 5,
    /// Latched fault.
    Faulted = 6,
    /// Latched emergency stop.
    EStopped = 7,
}

impl StateCode {
    /// Every state, at the index of its code.
    pub const ALL: [Self; 8] = [
        Self::Disabled,
        Self::Arming,
        Self::Armed,
        Self::Running,
        Self::Holding,
        Self::Stopping,
        Self::Faulted,
        Self::EStopped,
    ];

    /// The numeric code (atomics, streams).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The state of a numeric code; unknown codes read as `Faulted` (never as a benign
    /// state).
    pub fn from_code(code: u8) -> Self {
        Self::ALL
            .get(usize::from(code))
            .copied()
            .unwrap_or(Self::Faulted)
    }

    /// Whether the valve may be energised in this state.
    pub fn drives_valve(self) -> bool {
        matches!(self, Self::Running | Self::Holding | Self::Stopping)
    }

    /// The state's name as `ehsctl status` prints it: its serde name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Disabled => "disabled",
            Self::Arming => "arming",
            Self::Armed => "armed",
            Self::Running => "running",
            Self::Holding => "holding",
            Self::Stopping => "stopping",
            Self::Faulted => "faulted",
            Self::EStopped => "e-stopped",
        }
    }
}

impl From<&ehs_safety::State> for StateCode {
    fn from(s: &ehs_safety::State) -> Self {
        use ehs_safety::State;
        match s {
            State::Disabled => Self::Disabled,
            State::Arming { .. } => Self::Arming,
            State::Armed => Self::Armed,
            State::Running => Self::Running,
            State::Holding => Self::Holding,
            State::Stopping { .. } => Self::Stopping,
            State::Faulted(_) => Self::Faulted,
            State::EStopped(_) => Self::EStopped,
        }
    }
}

/// One control period as the control thread saw it. `Copy`, fixed size, no heap.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CycleRecord {
    /// Cycle number since start.
    pub cycle: u64,
    /// Time since the daemon started, s.
    pub t_s: f64,
    /// Safety state.
    pub state: StateCode,
    /// Latched fault code (0: none).
    pub fault_code: u16,
    /// The value that tripped the latched fault, SI units or a ratio (NaN: none).
    pub fault_value: f64,
    /// Measured (delayed) angle, rad (NaN: no valid frame yet).
    pub theta_meas_rad: f64,
    /// True plant angle (a simulated joint's, through `Core::set_truth`; NaN on a real
    /// joint), rad.
    pub theta_true_rad: f64,
    /// Angle the law acted on (predicted), rad.
    pub theta_used_rad: f64,
    /// Reference angle, rad.
    pub ref_rad: f64,
    /// Valve current commanded, A.
    pub current_a: f64,
    /// Measured load pressure, Pa (NaN if not measured).
    pub pl_pa: f64,
    /// Predictor divergence (measured - model, unfiltered), rad.
    pub divergence_rad: f64,
    /// The controller's online plant estimates.
    pub estimates: EstimateRecord,
    /// Age of the newest valid sensor frame, s.
    pub sensor_age_s: f64,
    /// Wake-up latency of this period, s.
    pub latency_s: f64,
    /// Execution time of the previous period, s.
    pub exec_s: f64,
    /// Periods that overran their deadline since start.
    pub overruns: u64,
    /// Deadlines missed in a row up to this period.
    pub consecutive_missed: u32,
    /// Received frames (all streams) that failed the E2E CRC check so far.
    pub rejected_frames: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_codes_round_trip_and_unknown_is_faulted() {
        for raw in 0..8u8 {
            assert_eq!(StateCode::from_code(raw) as u8, raw);
        }
        assert_eq!(StateCode::from_code(200), StateCode::Faulted);
    }

    #[test]
    fn the_name_is_the_serde_name_and_the_code_the_index() {
        for (i, s) in StateCode::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(s.code()), i);
            assert_eq!(serde_json::to_value(s).unwrap(), s.name());
        }
        assert_eq!(StateCode::EStopped.name(), "e-stopped");
    }
}
