//! `Emergency*` (fault events): the high nibble of byte 1 reserved, fault
//! code in bytes 2..=3, fault data in bytes 4..=7.

use super::error::{PayloadError, violation};
use super::signal::u16_at;
use crate::message::{Emergency, FaultCode, Node};

/// Writes bytes 2..=7; returns the high nibble of byte 1.
pub(super) fn encode(e: &Emergency, d: &mut [u8; 8]) -> u8 {
    d[2..4].copy_from_slice(&e.fault.0.to_le_bytes());
    d[4..8].copy_from_slice(&e.data);
    0
}

/// Reads a frame of `node`'s emergency stream whose CRC has been checked.
pub(super) fn decode(d: &[u8; 8], high_nibble: u8, node: Node) -> Result<Emergency, PayloadError> {
    if high_nibble != 0 {
        return Err(violation("Reserved", "bits 12..=15 must be zero").into());
    }
    Ok(Emergency {
        node,
        fault: FaultCode(u16_at(d, 2)),
        data: [d[4], d[5], d[6], d[7]],
    })
}
