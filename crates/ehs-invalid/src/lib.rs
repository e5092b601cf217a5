//! The one validation error of the workspace: [`Invalid`], a key and why its value is
//! refused. Every crate that validates parameters or a configuration section (the plant
//! model, the trajectories, the real-time settings, the CAN protocol, the controllers,
//! the safety limits, the configuration file) returns it, so that the configuration
//! loader names the file, the line and the key the same way for all of them.
//!
//! A leaf crate (no workspace dependency) because its users share no lower crate.
//!
//! ```
//! use ehs_invalid::Invalid;
//!
//! let e = Invalid::new("priority", "must be in 1..=99, got 0");
//! assert_eq!(e.to_string(), "priority: must be in 1..=99, got 0");
//! ```

/// A value that failed validation: its key and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct Invalid {
    /// The key within its section (dotted where nested, e.g. `smc.K` or
    /// `bus.ids.sensor`), or a constructor's argument name.
    pub key: &'static str,
    /// Why it was refused, e.g. `must be > 0, got -1`.
    pub reason: String,
}

impl Invalid {
    /// An `Invalid` for `key`.
    pub fn new(key: &'static str, reason: impl Into<String>) -> Self {
        Self {
            key,
            reason: reason.into(),
        }
    }
}
