//! `ValveCommand` (controller -> joint node): mode in the high nibble of
//! byte 1, set point and its inverse in bytes 2..=5, TTL in byte 6, the
//! supervisor state in byte 7.

use super::EncodeError;
use super::error::{PayloadError, Violation, violation};
use super::signal::{i16_at, quantise, to_i16};
use crate::config::ProtocolConfig;
use crate::message::{NodeState, ValveCommand, ValveMode};

/// Set-point value for 100 % of the rated current.
const FULL_SCALE: f64 = 16384.0;

/// Rules shared by the encoder and the decoder.
fn check(
    mode: ValveMode,
    set_point: i16,
    ttl_ms: u8,
    supervisor: NodeState,
) -> Result<(), Violation> {
    if i32::from(set_point).abs() > 16384 {
        return Err(violation("SetPoint", "beyond 100 % of the rated current"));
    }
    if mode != ValveMode::Active && set_point != 0 {
        return Err(violation("SetPoint", "must be zero unless Mode is Active"));
    }
    if ttl_ms == 0 {
        return Err(violation("Ttl", "must be at least 1 ms"));
    }
    if mode == ValveMode::Active
        && !matches!(
            supervisor,
            NodeState::Running | NodeState::Holding | NodeState::Stopping
        )
    {
        return Err(violation(
            "SupervisorState",
            "Active mode needs Running, Holding or Stopping",
        ));
    }
    Ok(())
}

/// Writes bytes 2..=7; returns the high nibble of byte 1.
pub(super) fn encode(
    c: &ValveCommand,
    cfg: &ProtocolConfig,
    d: &mut [u8; 8],
) -> Result<u8, EncodeError> {
    let per_amp = FULL_SCALE / cfg.rated_current_a;
    let raw = to_i16(
        quantise(c.current_a, per_amp, -16384, 16384, "SetPoint")?,
        "SetPoint",
    )?;
    check(c.mode, raw, c.ttl_ms, c.supervisor)?;
    d[2..4].copy_from_slice(&raw.to_le_bytes());
    d[4..6].copy_from_slice(&(!raw).to_le_bytes());
    d[6] = c.ttl_ms;
    d[7] = c.supervisor.raw();
    Ok(c.mode.raw())
}

/// Reads a frame whose CRC has been checked.
pub(super) fn decode(
    d: &[u8; 8],
    high_nibble: u8,
    cfg: &ProtocolConfig,
) -> Result<ValveCommand, PayloadError> {
    let mode = ValveMode::from_raw(high_nibble).ok_or(violation("Mode", "reserved value"))?;
    let set_point = i16_at(d, 2);
    if i16_at(d, 4) != !set_point {
        return Err(PayloadError::InverseMismatch);
    }
    let supervisor =
        NodeState::from_raw(d[7]).ok_or(violation("SupervisorState", "reserved value"))?;
    check(mode, set_point, d[6], supervisor)?;
    Ok(ValveCommand {
        mode,
        current_a: f64::from(set_point) * cfg.rated_current_a / FULL_SCALE,
        ttl_ms: d[6],
        supervisor,
    })
}
