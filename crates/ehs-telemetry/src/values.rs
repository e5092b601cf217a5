//! How a missing value is carried: absent (`None`) in the telemetry messages, `null` in
//! the JSON of the socket and the summary (read back as NaN).

use serde::{Deserialize, Deserializer};

/// `Some(x)` for a finite `x`, `None` for NaN and infinities (absent from the message).
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Deserialises a number, or `null` (how JSON carries NaN) as NaN: for
/// `#[serde(deserialize_with = "ehs_telemetry::nan_if_null")]`.
///
/// # Errors
///
/// What `deserializer` says of a value that is neither a number nor `null`.
pub fn nan_if_null<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

/// NaN: for `#[serde(default = "ehs_telemetry::nan")]`, a number a sender may leave out.
pub fn nan() -> f64 {
    f64::NAN
}
