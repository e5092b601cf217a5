//! `EStop*` (any source -> all nodes): the engaged bit in the high nibble of
//! byte 1, source in byte 2, cause in byte 3, bytes 4..=7 reserved.

use super::error::{PayloadError, violation};
use crate::message::{EStop, EStopCause, EStopSource};
use crate::stream::Stream;

/// The source byte each e-stop stream must carry.
fn source_of(stream: Stream) -> Option<EStopSource> {
    match stream {
        Stream::EStopButton => Some(EStopSource::ExternalButton),
        Stream::EStopOperator => Some(EStopSource::Operator),
        Stream::EStopController => Some(EStopSource::Controller),
        Stream::EStopJoint => Some(EStopSource::JointNode),
        _ => None,
    }
}

/// Writes bytes 2..=7; returns the high nibble of byte 1.
pub(super) fn encode(e: &EStop, d: &mut [u8; 8]) -> u8 {
    d[2] = e.source.raw();
    d[3] = e.cause.raw();
    u8::from(e.engaged)
}

/// Reads a frame of `stream` whose CRC has been checked.
pub(super) fn decode(d: &[u8; 8], high_nibble: u8, stream: Stream) -> Result<EStop, PayloadError> {
    if high_nibble & 0b1110 != 0 {
        return Err(violation("Reserved", "bits 13..=15 must be zero").into());
    }
    let source = EStopSource::from_raw(d[2]).ok_or(violation("Source", "reserved value"))?;
    if source_of(stream) != Some(source) {
        return Err(violation("Source", "does not match the frame's CAN ID").into());
    }
    let cause = EStopCause::from_raw(d[3]).ok_or(violation("Cause", "reserved value"))?;
    if d[4..].iter().any(|&b| b != 0) {
        return Err(violation("Reserved", "bytes 4..=7 must be zero").into());
    }
    Ok(EStop {
        source,
        cause,
        engaged: high_nibble & 1 != 0,
    })
}
