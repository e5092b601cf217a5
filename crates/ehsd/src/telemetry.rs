//! The fixed-size record the control thread pushes every period into a wait-free ring
//! for the supervisor (logs, histograms, CSV, black box).

use serde::Serialize;

use crate::estimates::EstimateRecord;

/// Safety state as a small code (the order of `ehs_safety::State`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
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
    /// Whether the valve may be energised in this state.
    pub fn drives_valve(self) -> bool {
        matches!(self, Self::Running | Self::Holding | Self::Stopping)
    }

    /// The state's name as `ehsctl status` prints it.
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

    /// From the raw code; unknown codes read as `Faulted` (never as a benign state).
    pub fn from_raw(raw: u8) -> Self {
        match raw {
            0 => Self::Disabled,
            1 => Self::Arming,
            2 => Self::Armed,
            3 => Self::Running,
            4 => Self::Holding,
            5 => Self::Stopping,
            7 => Self::EStopped,
            _ => Self::Faulted,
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
    /// True plant angle (simulated backend only; NaN on a real joint), rad.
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
    /// Consecutive overruns so far.
    pub overruns: u32,
    /// Received frames (all streams) that failed the E2E CRC check so far.
    pub rejected_frames: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_codes_round_trip_and_unknown_is_faulted() {
        for raw in 0..8u8 {
            assert_eq!(StateCode::from_raw(raw) as u8, raw);
        }
        assert_eq!(StateCode::from_raw(200), StateCode::Faulted);
    }
}
