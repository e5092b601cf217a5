//! Conversions between the codec's frames and the bus's frames.

use ehs_can::embedded_can::Frame as _;
use ehs_can::{Frame, Id, StandardId};
use ehs_protocol::{FrameView, RawFrame};

use crate::LinkError;

/// The bus frame for an encoded protocol frame (standard ID, data frame).
pub fn to_can_frame(raw: &RawFrame) -> Result<Frame, LinkError> {
    let bad_id = LinkError::BadId { id: raw.id };
    let id = StandardId::new(raw.id).ok_or(bad_id)?;
    // `payload` is at most 8 bytes, so this cannot fail.
    Frame::new(id, raw.payload()).ok_or(bad_id)
}

/// A received bus frame as the protocol decoder sees it.
pub fn frame_view(frame: &Frame) -> FrameView<'_> {
    let (id, extended) = match frame.id() {
        Id::Standard(id) => (u32::from(id.as_raw()), false),
        Id::Extended(id) => (id.as_raw(), true),
    };
    FrameView {
        id,
        extended,
        remote: frame.is_remote_frame(),
        data: frame.data(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_can::ExtendedId;

    #[test]
    fn frames_convert_both_ways() {
        let raw = RawFrame {
            id: 0x101,
            len: 8,
            data: [1, 2, 3, 4, 5, 6, 7, 8],
        };
        let frame = to_can_frame(&raw).expect("standard id");
        assert_eq!(frame.to_string(), "101#0102030405060708");
        let view = frame_view(&frame);
        assert_eq!(view, raw.view());
        let short = RawFrame { len: 3, ..raw };
        assert_eq!(
            frame_view(&to_can_frame(&short).expect("ok")).data,
            &[1, 2, 3]
        );
        assert_eq!(
            to_can_frame(&RawFrame { id: 0x800, ..raw }),
            Err(LinkError::BadId { id: 0x800 })
        );
    }

    #[test]
    fn extended_and_remote_frames_keep_their_flags() {
        let ext = Frame::new(ExtendedId::new(0x100).expect("valid"), &[0; 8]).expect("fits");
        let view = frame_view(&ext);
        assert!(view.extended && !view.remote);
        assert_eq!(view.id, 0x100);
        let remote = Frame::new_remote(StandardId::new(0x100).expect("valid"), 8).expect("fits");
        let view = frame_view(&remote);
        assert!(view.remote && !view.extended);
        assert!(view.data.is_empty());
    }
}
