//! Signal helpers the message families share: little-endian fields, and
//! physical values rounded to counts.

use super::EncodeError;

/// The little-endian `u16` at bytes `i..=i + 1`.
pub(super) fn u16_at(d: &[u8; 8], i: usize) -> u16 {
    u16::from_le_bytes([d[i], d[i + 1]])
}

/// The little-endian `i16` at bytes `i..=i + 1`.
pub(super) fn i16_at(d: &[u8; 8], i: usize) -> i16 {
    i16::from_le_bytes([d[i], d[i + 1]])
}

/// Rounds `value * per_unit` (counts) to an integer in `min..=max`.
pub(super) fn quantise(
    value: f64,
    per_unit: f64,
    min: i32,
    max: i32,
    signal: &'static str,
) -> Result<i32, EncodeError> {
    if !value.is_finite() {
        return Err(EncodeError::NotFinite { signal });
    }
    let counts = (value * per_unit).round();
    if !(counts >= f64::from(min) && counts <= f64::from(max)) {
        return Err(EncodeError::OutOfRange { signal });
    }
    // In range of i32 by the check above.
    Ok(counts as i32)
}

/// `raw` as an `i16` signal.
pub(super) fn to_i16(raw: i32, signal: &'static str) -> Result<i16, EncodeError> {
    i16::try_from(raw).map_err(|_| EncodeError::OutOfRange { signal })
}
