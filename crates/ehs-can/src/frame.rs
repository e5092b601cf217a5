use core::fmt;
use core::str::FromStr;

use embedded_can::{ExtendedId, Id, StandardId};

/// Most data bytes in a classic CAN frame.
const MAX_DLC: usize = 8;

/// A classic CAN 2.0 frame: standard or extended ID, 0..=8 data bytes, or a
/// remote request. `Copy`, fixed size, no heap.
///
/// The bus layer has its own frame type because a bus delivers any frame,
/// also those the protocol rejects (extended, remote, short), which the
/// link must see to count them; because [`SocketCanBus`](crate::SocketCanBus)
/// and [`MemoryBus`](crate::MemoryBus) must deliver the same type, whatever
/// the socket crate's own frames are; and because the real-time thread needs
/// it `Copy` and heap-free. It implements [`embedded_can::Frame`], which the
/// protocol's decoder reads directly.
///
/// Invariants: `len <= 8`; data bytes past `len` are zero; a remote frame has
/// no data bytes (its `len` is the requested DLC). So `==` compares frames as
/// they appear on the bus.
///
/// [`Display`](fmt::Display) and [`FromStr`] use the can-utils compact form
/// (`candump -L`, `cansend`): `123#DEADBEEF`, `1ABCDEF0#` (8 hex digits =
/// extended ID), `123#R` or `123#R4` (remote frame, optional DLC).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: Id,
    data: [u8; MAX_DLC],
    len: u8,
    remote: bool,
}

impl Frame {
    /// A data frame from parts already known to be valid; longer `data` is cut at 8 bytes.
    pub(crate) fn data_frame(id: Id, data: &[u8]) -> Self {
        let len = data.len().min(MAX_DLC);
        let mut bytes = [0; MAX_DLC];
        bytes[..len].copy_from_slice(&data[..len]);
        Self {
            id,
            data: bytes,
            len: len as u8,
            remote: false,
        }
    }

    /// A remote frame from parts already known to be valid; the DLC is capped at 8.
    pub(crate) fn remote_frame(id: Id, dlc: usize) -> Self {
        Self {
            id,
            data: [0; MAX_DLC],
            len: dlc.min(MAX_DLC) as u8,
            remote: true,
        }
    }
}

impl Frame {
    /// A data frame carrying all of `data`. Cannot fail: that `N` is at most
    /// 8 is checked at compile time.
    pub fn from_array<const N: usize>(id: impl Into<Id>, data: [u8; N]) -> Self {
        const {
            assert!(
                N <= MAX_DLC,
                "a classic CAN frame carries at most 8 data bytes"
            )
        };
        Self::data_frame(id.into(), &data)
    }
}

impl embedded_can::Frame for Frame {
    /// A data frame; `None` if `data` is longer than 8 bytes.
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        (data.len() <= MAX_DLC).then(|| Self::data_frame(id.into(), data))
    }

    /// A remote frame requesting `dlc` bytes; `None` if `dlc` exceeds 8.
    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= MAX_DLC).then(|| Self::remote_frame(id.into(), dlc))
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    /// The data bytes; empty for a remote frame.
    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..usize::from(self.len)]
        }
    }
}

impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.id {
            Id::Standard(id) => write!(f, "{:03X}#", id.as_raw())?,
            Id::Extended(id) => write!(f, "{:08X}#", id.as_raw())?,
        }
        if self.remote {
            f.write_str("R")?;
            if self.len > 0 {
                write!(f, "{}", self.len)?;
            }
        } else {
            for byte in &self.data[..usize::from(self.len)] {
                write!(f, "{byte:02X}")?;
            }
        }
        Ok(())
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Frame({self})")
    }
}

/// Why a string is not a frame in can-utils compact form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ParseFrameError {
    /// No `#` between ID and data.
    #[error("CAN frame text has no '#' between ID and data")]
    NoSeparator,
    /// The ID is not 3 hex digits (standard, <= 7FF) or 8 (extended, <= 1FFFFFFF).
    #[error("CAN ID must be 3 hex digits up to 7FF or 8 hex digits up to 1FFFFFFF")]
    BadId,
    /// The data is not pairs of hex digits (optionally separated by `.`).
    #[error("CAN data must be pairs of hex digits")]
    BadData,
    /// More than 8 data bytes, or a remote DLC above 8.
    #[error("classic CAN frames carry at most 8 data bytes")]
    TooLong,
}

impl FromStr for Frame {
    type Err = ParseFrameError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let (id_text, data_text) = text.split_once('#').ok_or(ParseFrameError::NoSeparator)?;
        let id = parse_id(id_text)?;
        if let Some(dlc_text) = data_text.strip_prefix('R') {
            let dlc = match dlc_text {
                "" => 0,
                digit => digit
                    .parse::<usize>()
                    .map_err(|_| ParseFrameError::BadData)?,
            };
            return embedded_can::Frame::new_remote(id, dlc).ok_or(ParseFrameError::TooLong);
        }
        let mut data = [0u8; MAX_DLC];
        let mut len = 0;
        let mut digits = data_text.bytes().filter(|&b| b != b'.');
        while let Some(high) = digits.next() {
            let low = digits.next().ok_or(ParseFrameError::BadData)?;
            let slot = data.get_mut(len).ok_or(ParseFrameError::TooLong)?;
            *slot = hex_value(high)? << 4 | hex_value(low)?;
            len += 1;
        }
        Ok(Self::data_frame(id, &data[..len]))
    }
}

fn parse_id(text: &str) -> Result<Id, ParseFrameError> {
    if !text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(ParseFrameError::BadId);
    }
    let raw = u32::from_str_radix(text, 16).map_err(|_| ParseFrameError::BadId)?;
    let id = match text.len() {
        3 => u16::try_from(raw)
            .ok()
            .and_then(StandardId::new)
            .map(Id::Standard),
        8 => ExtendedId::new(raw).map(Id::Extended),
        _ => None,
    };
    id.ok_or(ParseFrameError::BadId)
}

fn hex_value(digit: u8) -> Result<u8, ParseFrameError> {
    match digit {
        b'0'..=b'9' => Ok(digit - b'0'),
        b'a'..=b'f' => Ok(digit - b'a' + 10),
        b'A'..=b'F' => Ok(digit - b'A' + 10),
        _ => Err(ParseFrameError::BadData),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::Frame as _;

    fn std_id(raw: u16) -> StandardId {
        StandardId::new(raw).expect("valid standard id")
    }

    fn ext_id(raw: u32) -> ExtendedId {
        ExtendedId::new(raw).expect("valid extended id")
    }

    #[test]
    fn data_frame_follows_embedded_can() {
        let frame = Frame::new(std_id(0x123), &[1, 2, 3]).expect("3 bytes fit");
        assert_eq!(frame.id(), Id::Standard(std_id(0x123)));
        assert!(frame.is_standard() && !frame.is_extended());
        assert!(frame.is_data_frame() && !frame.is_remote_frame());
        assert_eq!(frame.dlc(), 3);
        assert_eq!(frame.data(), &[1, 2, 3]);
    }

    #[test]
    fn extended_and_empty_frames() {
        let frame = Frame::new(ext_id(0x1ABC_DEF0), &[]).expect("empty fits");
        assert!(frame.is_extended());
        assert_eq!(frame.dlc(), 0);
        assert!(frame.data().is_empty());
    }

    #[test]
    fn from_array_is_new_without_the_option() {
        let id = std_id(0x101);
        assert_eq!(
            Frame::new(id, &[1, 2, 3]),
            Some(Frame::from_array(id, [1, 2, 3]))
        );
        assert_eq!(
            Frame::from_array(id, [0xAB; 8]).to_string(),
            "101#ABABABABABABABAB"
        );
        assert_eq!(Frame::from_array(ext_id(5), []).to_string(), "00000005#");
    }

    #[test]
    fn nine_bytes_are_refused() {
        assert_eq!(Frame::new(std_id(1), &[0; 9]), None);
        assert!(Frame::new(std_id(1), &[0; 8]).is_some());
    }

    #[test]
    fn remote_frame_has_dlc_but_no_data() {
        let frame = Frame::new_remote(std_id(0x10), 4).expect("dlc 4");
        assert!(frame.is_remote_frame());
        assert_eq!(frame.dlc(), 4);
        assert!(frame.data().is_empty());
        assert_eq!(Frame::new_remote(std_id(0x10), 9), None);
    }

    #[test]
    fn same_bytes_on_the_bus_compare_equal() {
        let a = Frame::new(std_id(5), &[7, 8]).expect("fits");
        let b: Frame = "005#0708".parse().expect("parses");
        assert_eq!(a, b);
        assert_ne!(a, Frame::new(ext_id(5), &[7, 8]).expect("fits"));
        assert_ne!(a, Frame::new(std_id(5), &[7, 8, 0]).expect("fits"));
    }

    #[test]
    fn display_matches_candump_log_format() {
        let cases = [
            (
                Frame::new(std_id(0x123), &[0xDE, 0xAD, 0xBE, 0xEF]),
                "123#DEADBEEF",
            ),
            (Frame::new(std_id(0x7), &[]), "007#"),
            (Frame::new(ext_id(0x1ABC_DEF0), &[0, 1]), "1ABCDEF0#0001"),
            (Frame::new_remote(std_id(0x42), 0), "042#R"),
            (Frame::new_remote(ext_id(0x42), 8), "00000042#R8"),
        ];
        for (frame, text) in cases {
            let frame = frame.expect("valid");
            assert_eq!(frame.to_string(), text);
            assert_eq!(text.parse::<Frame>(), Ok(frame), "{text}");
        }
    }

    #[test]
    fn parse_accepts_dots_and_lower_case() {
        let frame: Frame = "1aB#de.ad.be.ef".parse().expect("parses");
        assert_eq!(frame.to_string(), "1AB#DEADBEEF");
    }

    #[test]
    fn parse_rejects_malformed_text() {
        let cases = [
            ("123", ParseFrameError::NoSeparator),
            ("800#", ParseFrameError::BadId),
            ("12#00", ParseFrameError::BadId),
            ("20000000#", ParseFrameError::BadId),
            ("+12#", ParseFrameError::BadId),
            ("123#0", ParseFrameError::BadData),
            ("123#0G", ParseFrameError::BadData),
            ("123#000102030405060708", ParseFrameError::TooLong),
            ("123#R9", ParseFrameError::TooLong),
            ("123#Rx", ParseFrameError::BadData),
        ];
        for (text, error) in cases {
            assert_eq!(text.parse::<Frame>(), Err(error), "{text}");
        }
    }
}
