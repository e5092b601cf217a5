//! CRC-8/AUTOSAR (polynomial 0x2F, init 0xFF, final XOR 0xFF) and the
//! AUTOSAR E2E Profile 2 checksum built on it.

/// Generator polynomial of CRC-8/AUTOSAR ("8H2F").
const POLY: u8 = 0x2F;
/// Start value and final XOR of CRC-8/AUTOSAR.
const INIT_XOR: u8 = 0xFF;

/// Byte-wise lookup table, built at compile time.
const TABLE: [u8; 256] = build_table();

const fn build_table() -> [u8; 256] {
    let mut table = [0u8; 256];
    let mut byte = 0;
    while byte < 256 {
        let mut crc = byte as u8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ POLY
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[byte] = crc;
        byte += 1;
    }
    table
}

#[inline]
fn step(crc: u8, byte: u8) -> u8 {
    TABLE[usize::from(crc ^ byte)]
}

/// CRC-8/AUTOSAR of `bytes`.
#[cfg(test)]
fn crc8_autosar(bytes: &[u8]) -> u8 {
    bytes.iter().fold(INIT_XOR, |crc, &b| step(crc, b)) ^ INIT_XOR
}

/// E2E Profile 2 CRC of a frame: CRC-8/AUTOSAR over bytes 1..=7 followed by
/// `data_id` (the entry of the message's data ID list selected by the
/// frame's alive counter). Byte 0 (the CRC itself) is not covered.
#[inline]
pub(crate) fn profile2(frame: &[u8; 8], data_id: u8) -> u8 {
    let crc = frame[1..].iter().fold(INIT_XOR, |crc, &b| step(crc, b));
    step(crc, data_id) ^ INIT_XOR
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-serial reference implementation, independent of the table.
    fn reference(bytes: &[u8]) -> u8 {
        let mut crc = INIT_XOR;
        for &b in bytes {
            crc ^= b;
            for _ in 0..8 {
                crc = if crc & 0x80 != 0 {
                    (crc << 1) ^ POLY
                } else {
                    crc << 1
                };
            }
        }
        crc ^ INIT_XOR
    }

    #[test]
    fn check_value_matches_catalogue() {
        assert_eq!(crc8_autosar(b"123456789"), 0xDF);
        assert_eq!(reference(b"123456789"), 0xDF);
    }

    #[test]
    fn autosar_spec_examples() {
        // Examples from the AUTOSAR CRC library specification (8H2F).
        assert_eq!(crc8_autosar(&[0x00, 0x00, 0x00, 0x00]), 0x12);
        assert_eq!(crc8_autosar(&[0xF2, 0x01, 0x83]), 0xC2);
        assert_eq!(crc8_autosar(&[0x0F, 0xAA, 0x00, 0x55]), 0xC6);
        assert_eq!(crc8_autosar(&[0x00, 0xFF, 0x55, 0x11]), 0x77);
        assert_eq!(
            crc8_autosar(&[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF]),
            0x11
        );
        assert_eq!(crc8_autosar(&[0x92, 0x6B, 0x55]), 0x33);
        assert_eq!(crc8_autosar(&[0xFF, 0xFF, 0xFF, 0xFF]), 0x6C);
    }

    #[test]
    fn table_matches_bitwise_reference() {
        for a in 0..=255u8 {
            for b in [0x00, 0x5A, 0xFF] {
                assert_eq!(crc8_autosar(&[a, b]), reference(&[a, b]));
            }
        }
    }

    #[test]
    fn profile2_covers_bytes_1_to_7_then_data_id() {
        let frame = [0xEE, 0x13, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77];
        let mut expect = frame[1..].to_vec();
        expect.push(0x9C);
        assert_eq!(profile2(&frame, 0x9C), reference(&expect));
        // Byte 0 is not covered.
        let mut other = frame;
        other[0] = 0x00;
        assert_eq!(profile2(&other, 0x9C), profile2(&frame, 0x9C));
    }
}
