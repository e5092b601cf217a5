//! The controller's online plant estimates as the record carries them: the workspace's
//! one estimates type (`ehs_telemetry::Estimates`, which `ehs_control` laws return),
//! `Copy`, fixed size, taken on the control thread every period without allocating.

pub use ehs_telemetry::{Estimates, Implausible};
