//! Former conversions between the codec's frames and the bus's frames,
//! kept for callers in `ehsd` and `ehs-node`. The protocol's decoder now
//! reads a bus [`Frame`] as it is, and a [`RawFrame`] goes onto the bus with
//! [`Frame::from_array`]; remove these once no caller is left.

use ehs_can::Frame;
use ehs_protocol::RawFrame;

use crate::LinkError;

/// The bus frame for an encoded protocol frame. Never fails (a [`RawFrame`]
/// always has a standard ID and 8 bytes); the `Result` is kept for callers
/// written against the fallible version.
pub fn to_can_frame(raw: &RawFrame) -> Result<Frame, LinkError> {
    Ok(Frame::from_array(raw.id, raw.data))
}

/// The decoder's input for a received bus frame: the frame itself.
pub fn frame_view(frame: &Frame) -> &Frame {
    frame
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_can::StandardId;

    #[test]
    fn shims_keep_the_frame_as_it_is() {
        let raw = RawFrame {
            id: StandardId::new(0x101).expect("valid"),
            data: [1, 2, 3, 4, 5, 6, 7, 8],
        };
        let frame = to_can_frame(&raw).expect("never fails");
        assert_eq!(frame.to_string(), "101#0102030405060708");
        assert_eq!(frame_view(&frame), &frame);
    }
}
