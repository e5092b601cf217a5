//! The daemon's reported types, one per idea, and the telemetry's messages:
//!
//! * [`StateCode`]: the joint's run state as every output reports it;
//! * [`Percentiles`], [`LatencyStats`]: the latency summary;
//! * [`Estimates`], [`Implausible`]: the controller's online plant estimates;
//! * [`finite`], [`nan_if_null`]: how a missing value is carried;
//! * the telemetry's fields, declared once in [`telemetry_fields!`] (`fields.rs`), and
//!   what is generated from them: one control period as the recorders and the live
//!   stream carry it ([`Telemetry`]), the telemetry CSV's [`csv_columns`] and
//!   [`Cell`]s, the `ehsctl telemetry` line ([`TelemetryLine`], [`LINE_COLUMNS`]), the
//!   list [`FIELDS`];
//! * an event of the recording ([`Event`]: a state change, a fault, an operator
//!   command, a reload).
//!
//! Every field is named with its SI unit (`_rad`, `_a`, `_pa`, `_s`, `_us`, ...) or is a
//! count, a code or a ratio said so by its name. [`Telemetry`] is flat and numeric only
//! (state and fault as numeric codes), so that PlotJuggler plots it as it comes; a value
//! the source does not have (the true angle on a real joint, the daemon's latency in an
//! offline simulation, an estimate of a law without adaptation) is absent, never NaN. The
//! daemon (`ehsd`) and the offline simulator (`ehs-sim compare`) write the same messages,
//! so that a rig run and its simulation open side by side. The messages have JSON
//! schemas (`schemars::JsonSchema`), with the doc comments as the fields' descriptions.
//!
//! A leaf crate (serde and schemars only), so that every crate that produces or reports
//! these values (the real-time groundwork, the control laws, the safety machine, the
//! control loop, the socket, the daemon, the simulator) uses the same types.

mod estimates;
mod event;
mod fields;
mod latency;
mod message;
mod state;
mod values;

pub use estimates::{Estimates, Implausible};
pub use event::{Event, EventKind};
pub use fields::{Cell, Field, LineColumn, LineValue};
pub use latency::{LatencyStats, Percentiles};
pub use message::{FIELDS, LINE_COLUMNS, LINE_LEN, Telemetry, TelemetryLine, csv_columns};
pub use state::StateCode;
pub use values::{finite, nan, nan_if_null};

/// The version of these messages' layout, in every recording's metadata: a renamed,
/// removed or retyped field bumps it (an added optional field does not). 2: `/latency`
/// carries its percentiles as `wakeup_latency_us` and `exec_time_us` objects (the
/// summary's), `/events` the state by name only (`state`).
pub const SCHEMA_VERSION: u32 = 2;

#[cfg(test)]
mod tests;
