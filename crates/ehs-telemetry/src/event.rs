//! Something that happened at one instant of the run, as the recording's `/events`
//! carries it.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::StateCode;

/// What an [`Event`] reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The safety state changed (to a state that is not a fault).
    State,
    /// A fault or an e-stop latched.
    Fault,
    /// An operator command was accepted or refused.
    Command,
    /// The configuration was reloaded (or the reload refused).
    Reload,
    /// A telemetry sink failed and was stopped.
    Sink,
}

/// Something that happened at one instant of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Event {
    /// Time since the start of the run on the same clock as [`crate::Telemetry::t_s`], s.
    pub t_s: f64,
    /// What happened.
    pub kind: EventKind,
    /// Safety state after it, by name (`disabled`, `arming`, ..., `e-stopped`; its code
    /// is the period's `state_code`).
    pub state: StateCode,
    /// Latched fault code (0: none).
    pub fault_code: u16,
    /// What happened, in words (the log's line).
    pub text: String,
}
