//! `Heartbeat*` (every node, periodic): the error-passive bit in the high
//! nibble of byte 1, node state in byte 2, fault code in bytes 3..=4, the
//! receive error counts in bytes 5..=7.

use super::error::{PayloadError, violation};
use super::signal::u16_at;
use crate::message::{FaultCode, Heartbeat, Node, NodeState};

/// Writes bytes 2..=7; returns the high nibble of byte 1.
pub(super) fn encode(h: &Heartbeat, d: &mut [u8; 8]) -> u8 {
    d[2] = h.state.raw();
    d[3..5].copy_from_slice(&h.fault.0.to_le_bytes());
    d[5] = h.bad_crc_count;
    d[6] = h.lost_count;
    d[7] = h.sequence_error_count;
    u8::from(h.error_passive)
}

/// Reads a frame of `node`'s heartbeat whose CRC has been checked.
pub(super) fn decode(d: &[u8; 8], high_nibble: u8, node: Node) -> Result<Heartbeat, PayloadError> {
    if high_nibble & 0b1110 != 0 {
        return Err(violation("Reserved", "bits 13..=15 must be zero").into());
    }
    let state = NodeState::from_raw(d[2]).ok_or(violation("NodeState", "reserved value"))?;
    Ok(Heartbeat {
        node,
        state,
        fault: FaultCode(u16_at(d, 3)),
        bad_crc_count: d[5],
        lost_count: d[6],
        sequence_error_count: d[7],
        error_passive: high_nibble & 1 != 0,
    })
}
