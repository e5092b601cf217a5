//! The joint's run state as every output reports it.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The joint's safety state as the daemon reports it: the one reported state of every
/// output (the control thread's record, `ehsctl status` and `telemetry`, the events of
/// the recording, the telemetry CSV, the summary), by its serde name (`disabled` ..
/// `e-stopped`) in text and JSON, by its numeric [`code`] in atomics and the telemetry
/// messages (the order of `ehs_safety::State`, from which it is taken). The CAN
/// protocol's heartbeat state is derived from it (`ehs_loop::telemetry::node_state`).
///
/// [`code`]: StateCode::code
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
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

    /// The numeric code (atomics, telemetry messages).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// How severe the state is, for the exoskeleton's state of several joints' (the most
    /// severe joint's): the codes are numbered in that order, from disabled to e-stopped.
    pub const fn severity(self) -> u8 {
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

    /// Whether a fault or an e-stop is latched.
    pub fn latched(self) -> bool {
        matches!(self, Self::Faulted | Self::EStopped)
    }

    /// The state's name: its serde name.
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

impl std::fmt::Display for StateCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// A state equals its name (`StateCode::Running == "running"`).
impl PartialEq<&str> for StateCode {
    fn eq(&self, name: &&str) -> bool {
        self.name() == *name
    }
}
