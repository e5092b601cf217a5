//! `Sensor` (joint node -> controller): status bits in the high nibble of
//! byte 1, the angle in bytes 2..=3, the two pressures in bytes 4..=7.

use super::EncodeError;
use super::signal::{i16_at, quantise, to_i16, u16_at};
use crate::message::{SensorFrame, SensorStatus};

/// Angle counts per radian (1e-4 rad/bit).
const ANGLE_COUNTS_PER_RAD: f64 = 1e4;
/// Raw angle meaning "invalid".
const ANGLE_INVALID: i16 = i16::MIN;
/// Pascal per pressure count (1 kPa/bit).
const PA_PER_COUNT: f64 = 1000.0;
/// Raw pressure meaning "not available".
const PRESSURE_NA: u16 = u16::MAX;

fn encode_pressure(p_pa: Option<f64>, signal: &'static str) -> Result<u16, EncodeError> {
    match p_pa {
        None => Ok(PRESSURE_NA),
        Some(p) => {
            let raw = quantise(p, 1.0 / PA_PER_COUNT, 0, i32::from(PRESSURE_NA) - 1, signal)?;
            u16::try_from(raw).map_err(|_| EncodeError::OutOfRange { signal })
        }
    }
}

fn decode_pressure(raw: u16) -> Option<f64> {
    (raw != PRESSURE_NA).then(|| f64::from(raw) * PA_PER_COUNT)
}

/// Writes bytes 2..=7; returns the high nibble of byte 1.
pub(super) fn encode(s: &SensorFrame, d: &mut [u8; 8]) -> Result<u8, EncodeError> {
    let angle = match s.angle_rad {
        None => ANGLE_INVALID,
        Some(a) => to_i16(
            quantise(a, ANGLE_COUNTS_PER_RAD, -32767, 32767, "Angle")?,
            "Angle",
        )?,
    };
    d[2..4].copy_from_slice(&angle.to_le_bytes());
    d[4..6].copy_from_slice(&encode_pressure(s.p1_pa, "P1")?.to_le_bytes());
    d[6..8].copy_from_slice(&encode_pressure(s.p2_pa, "P2")?.to_le_bytes());
    Ok(s.status.to_nibble())
}

/// Reads a frame whose CRC has been checked; every payload is valid.
pub(super) fn decode(d: &[u8; 8], high_nibble: u8) -> SensorFrame {
    let angle = i16_at(d, 2);
    SensorFrame {
        status: SensorStatus::from_nibble(high_nibble),
        angle_rad: (angle != ANGLE_INVALID).then(|| f64::from(angle) / ANGLE_COUNTS_PER_RAD),
        p1_pa: decode_pressure(u16_at(d, 4)),
        p2_pa: decode_pressure(u16_at(d, 6)),
    }
}
