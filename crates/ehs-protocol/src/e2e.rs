//! The E2E protection of a frame (AUTOSAR Profile 2): the alive counter in
//! the low nibble of byte 1 and the CRC in byte 0, over bytes 1..=7 and the
//! data ID the counter selects from the stream's list. The codec fills in
//! bytes 1..=7; this layer seals and checks them.

use crate::config::DataIdList;
use crate::crc;

/// The alive counter of a frame (0..=15).
pub(crate) const fn counter(frame: &[u8; 8]) -> u8 {
    frame[1] & 0x0F
}

/// Puts `counter` (0..=15) into the low nibble of byte 1 and the CRC over
/// the frame and the data ID `list[counter]` into byte 0.
pub(crate) fn seal(frame: &mut [u8; 8], counter: u8, list: &DataIdList) {
    frame[1] = (frame[1] & 0xF0) | (counter & 0x0F);
    frame[0] = crc::profile2(frame, list[usize::from(counter & 0x0F)]);
}

/// Whether byte 0 is the CRC the frame's own counter and `list` call for.
pub(crate) fn is_intact(frame: &[u8; 8], list: &DataIdList) -> bool {
    crc::profile2(frame, list[usize::from(counter(frame))]) == frame[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seal_sets_counter_and_crc_and_keeps_the_high_nibble() {
        let list: DataIdList = core::array::from_fn(|i| 0x30 + i as u8);
        let mut frame = [0xAA, 0x5F, 1, 2, 3, 4, 5, 6];
        seal(&mut frame, 9, &list);
        assert_eq!(frame[1], 0x59);
        assert_eq!(counter(&frame), 9);
        assert_eq!(frame[0], crc::profile2(&frame, 0x39));
        assert!(is_intact(&frame, &list));
        frame[7] ^= 0x80;
        assert!(!is_intact(&frame, &list));
    }
}
