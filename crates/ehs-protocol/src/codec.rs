//! Frame encoding and decoding.

use crate::config::{ProtocolConfig, Stream};
use crate::crc;
use crate::message::{
    EStop, EStopCause, EStopSource, Emergency, FaultCode, Heartbeat, Message, Node, NodeState,
    SensorFrame, SensorStatus, ValveCommand, ValveMode,
};

/// Data length of every protocol frame.
pub const FRAME_LEN: usize = 8;

/// Set-point value for 100 % of the rated current.
const FULL_SCALE: f64 = 16384.0;
/// Angle counts per radian (1e-4 rad/bit).
const ANGLE_COUNTS_PER_RAD: f64 = 1e4;
/// Raw angle meaning "invalid".
const ANGLE_INVALID: i16 = i16::MIN;
/// Pascal per pressure count (1 kPa/bit).
const PA_PER_COUNT: f64 = 1000.0;
/// Raw pressure meaning "not available".
const PRESSURE_NA: u16 = u16::MAX;

/// An encoded classic CAN data frame with a standard ID.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RawFrame {
    /// Standard 11-bit identifier.
    pub id: u16,
    /// Data length code; the encoder always sets 8. Values above 8 mean 8,
    /// as in classic CAN.
    pub len: u8,
    /// Payload (bytes beyond `len` are ignored).
    pub data: [u8; 8],
}

impl RawFrame {
    /// The payload bytes, `len` of them (at most 8).
    pub fn payload(&self) -> &[u8] {
        let len = usize::from(self.len).min(FRAME_LEN);
        &self.data[..len]
    }

    /// This frame as a decoder input (standard ID, data frame).
    pub fn view(&self) -> FrameView<'_> {
        FrameView {
            id: u32::from(self.id),
            extended: false,
            remote: false,
            data: self.payload(),
        }
    }

    /// Recomputes the E2E CRC (byte 0) from bytes 1..=7, using the data ID
    /// of the frame's stream and alive counter. For fault injection (a
    /// corrupted value with a valid CRC) and fuzzing; `encode` already
    /// produces sealed frames.
    pub fn reseal(&mut self, cfg: &ProtocolConfig) -> Result<(), EncodeError> {
        let stream = cfg
            .stream_of(u32::from(self.id))
            .ok_or(EncodeError::UnknownId(self.id))?;
        let data_id = cfg.data_ids(stream)[usize::from(self.data[1] & 0x0F)];
        self.data[0] = crc::profile2(&self.data, data_id);
        Ok(())
    }
}

/// A received frame as the decoder sees it (build it from a socket frame).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameView<'a> {
    /// CAN identifier (11 or 29 bits).
    pub id: u32,
    /// The frame has a 29-bit identifier.
    pub extended: bool,
    /// The frame is a remote transmission request.
    pub remote: bool,
    /// Payload bytes.
    pub data: &'a [u8],
}

/// Why a message could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// Alive counters are 4 bits.
    #[error("alive counter {0} is out of range 0..=15")]
    CounterOutOfRange(u8),
    /// NaN or infinite physical value.
    #[error("{signal} is not finite")]
    NotFinite {
        /// DBC signal name.
        signal: &'static str,
    },
    /// Physical value outside the signal's valid range.
    #[error("{signal} is outside its valid range")]
    OutOfRange {
        /// DBC signal name.
        signal: &'static str,
    },
    /// Value not allowed in combination with the rest of the frame.
    #[error("{signal}: {reason}")]
    InvalidValue {
        /// DBC signal name.
        signal: &'static str,
        /// One-line reason.
        reason: &'static str,
    },
    /// `RawFrame::reseal` on an ID that no stream uses.
    #[error("no stream is configured with CAN ID 0x{0:03X}")]
    UnknownId(u16),
}

/// Why a frame was rejected. Checked in this order: frame kind, ID, length,
/// CRC, content.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// 29-bit identifiers are not part of the protocol.
    #[error("extended (29-bit) frame 0x{id:08X} is not part of the protocol")]
    Extended {
        /// CAN identifier.
        id: u32,
    },
    /// Remote frames are not part of the protocol.
    #[error("remote frame 0x{id:03X} is not part of the protocol")]
    Remote {
        /// CAN identifier.
        id: u32,
    },
    /// No stream is configured with this ID.
    #[error("CAN ID 0x{id:03X} is not part of the protocol")]
    UnknownId {
        /// CAN identifier.
        id: u32,
    },
    /// Every frame carries exactly 8 data bytes.
    #[error("frame 0x{id:03X} has {len} data bytes, expected 8")]
    BadLength {
        /// CAN identifier.
        id: u32,
        /// Received data length.
        len: usize,
    },
    /// E2E CRC mismatch (corruption, or a frame of another stream).
    #[error("frame 0x{id:03X} fails its E2E CRC")]
    BadCrc {
        /// CAN identifier.
        id: u32,
    },
    /// Valve command set point and its inverse disagree.
    #[error("frame 0x{id:03X}: set point and its inverse disagree")]
    InverseMismatch {
        /// CAN identifier.
        id: u32,
    },
    /// A reserved or inconsistent value behind a valid CRC.
    #[error("frame 0x{id:03X}: {signal}: {reason}")]
    InvalidValue {
        /// CAN identifier.
        id: u32,
        /// DBC signal name.
        signal: &'static str,
        /// One-line reason.
        reason: &'static str,
    },
}

/// A content rule broken by a frame or message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Violation {
    pub(crate) signal: &'static str,
    pub(crate) reason: &'static str,
}

const fn violation(signal: &'static str, reason: &'static str) -> Violation {
    Violation { signal, reason }
}

impl From<Violation> for EncodeError {
    fn from(v: Violation) -> Self {
        Self::InvalidValue {
            signal: v.signal,
            reason: v.reason,
        }
    }
}

/// Errors found in an 8-byte payload of a known stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PayloadError {
    BadLength(usize),
    BadCrc,
    InverseMismatch,
    Invalid(Violation),
}

impl From<Violation> for PayloadError {
    fn from(v: Violation) -> Self {
        Self::Invalid(v)
    }
}

impl PayloadError {
    fn at(self, id: u32) -> DecodeError {
        match self {
            Self::BadLength(len) => DecodeError::BadLength { id, len },
            Self::BadCrc => DecodeError::BadCrc { id },
            Self::InverseMismatch => DecodeError::InverseMismatch { id },
            Self::Invalid(v) => DecodeError::InvalidValue {
                id,
                signal: v.signal,
                reason: v.reason,
            },
        }
    }
}

/// Rules shared by the encoder and the decoder for valve commands.
fn check_valve_command(
    mode: ValveMode,
    set_point: i16,
    ttl_ms: u8,
    supervisor: NodeState,
) -> Result<(), Violation> {
    if i32::from(set_point).abs() > 16384 {
        return Err(violation("SetPoint", "beyond 100 % of the rated current"));
    }
    if mode != ValveMode::Active && set_point != 0 {
        return Err(violation("SetPoint", "must be zero unless Mode is Active"));
    }
    if ttl_ms == 0 {
        return Err(violation("Ttl", "must be at least 1 ms"));
    }
    if mode == ValveMode::Active
        && !matches!(
            supervisor,
            NodeState::Running | NodeState::Holding | NodeState::Stopping
        )
    {
        return Err(violation(
            "SupervisorState",
            "Active mode needs Running, Holding or Stopping",
        ));
    }
    Ok(())
}

/// The source byte each e-stop stream must carry.
fn estop_source(stream: Stream) -> Option<EStopSource> {
    match stream {
        Stream::EStopButton => Some(EStopSource::ExternalButton),
        Stream::EStopOperator => Some(EStopSource::Operator),
        Stream::EStopController => Some(EStopSource::Controller),
        Stream::EStopJoint => Some(EStopSource::JointNode),
        _ => None,
    }
}

/// Rounds `value * per_unit` (counts) to an integer in `min..=max`.
fn quantise(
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

fn encode_pressure(p_pa: Option<f64>, signal: &'static str) -> Result<u16, EncodeError> {
    match p_pa {
        None => Ok(PRESSURE_NA),
        Some(p) => {
            let raw = quantise(p, 1.0 / PA_PER_COUNT, 0, i32::from(PRESSURE_NA) - 1, signal)?;
            u16::try_from(raw).map_err(|_| EncodeError::OutOfRange { signal })
        }
    }
}

fn to_i16(raw: i32, signal: &'static str) -> Result<i16, EncodeError> {
    i16::try_from(raw).map_err(|_| EncodeError::OutOfRange { signal })
}

/// Encodes `msg` with alive counter `counter` (0..=15) into a sealed frame
/// on the message's stream.
///
/// Physical values are rounded to the nearest count and must then lie in
/// the signal's valid range; nothing is clamped. NaN/∞ are errors (use
/// `None` for an invalid angle or unavailable pressure).
pub fn encode(msg: &Message, counter: u8, cfg: &ProtocolConfig) -> Result<RawFrame, EncodeError> {
    if counter > 0x0F {
        return Err(EncodeError::CounterOutOfRange(counter));
    }
    let mut d = [0u8; FRAME_LEN];
    let high_nibble = match msg {
        Message::ValveCommand(c) => {
            let per_amp = FULL_SCALE / cfg.rated_current_a;
            let raw = to_i16(
                quantise(c.current_a, per_amp, -16384, 16384, "SetPoint")?,
                "SetPoint",
            )?;
            check_valve_command(c.mode, raw, c.ttl_ms, c.supervisor)?;
            d[2..4].copy_from_slice(&raw.to_le_bytes());
            d[4..6].copy_from_slice(&(!raw).to_le_bytes());
            d[6] = c.ttl_ms;
            d[7] = c.supervisor.raw();
            c.mode.raw()
        }
        Message::Sensor(s) => {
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
            s.status.to_nibble()
        }
        Message::EStop(e) => {
            d[2] = e.source.raw();
            d[3] = e.cause.raw();
            u8::from(e.engaged)
        }
        Message::Heartbeat(h) => {
            d[2] = h.state.raw();
            d[3..5].copy_from_slice(&h.fault.0.to_le_bytes());
            d[5] = h.bad_crc_count;
            d[6] = h.lost_count;
            d[7] = h.sequence_error_count;
            u8::from(h.error_passive)
        }
        Message::Emergency(e) => {
            d[2..4].copy_from_slice(&e.fault.0.to_le_bytes());
            d[4..8].copy_from_slice(&e.data);
            0
        }
    };
    d[1] = high_nibble << 4 | counter;
    let stream = msg.stream();
    d[0] = crc::profile2(&d, cfg.data_ids(stream)[usize::from(counter)]);
    Ok(RawFrame {
        id: cfg.id(stream),
        len: FRAME_LEN as u8,
        data: d,
    })
}

/// Decodes and verifies a received frame; returns the message and its
/// alive counter. Sequence checking is the job of [`crate::Receiver`].
pub fn decode(frame: FrameView<'_>, cfg: &ProtocolConfig) -> Result<(Message, u8), DecodeError> {
    if frame.extended {
        return Err(DecodeError::Extended { id: frame.id });
    }
    if frame.remote {
        return Err(DecodeError::Remote { id: frame.id });
    }
    let stream = cfg
        .stream_of(frame.id)
        .ok_or(DecodeError::UnknownId { id: frame.id })?;
    decode_payload(stream, frame.data, cfg).map_err(|e| e.at(frame.id))
}

/// Length, CRC and content checks of a frame already known to belong to
/// `stream`.
pub(crate) fn decode_payload(
    stream: Stream,
    data: &[u8],
    cfg: &ProtocolConfig,
) -> Result<(Message, u8), PayloadError> {
    let d: &[u8; FRAME_LEN] = data
        .try_into()
        .map_err(|_| PayloadError::BadLength(data.len()))?;
    let counter = d[1] & 0x0F;
    let high_nibble = d[1] >> 4;
    if crc::profile2(d, cfg.data_ids(stream)[usize::from(counter)]) != d[0] {
        return Err(PayloadError::BadCrc);
    }
    let u16_at = |i: usize| u16::from_le_bytes([d[i], d[i + 1]]);
    let i16_at = |i: usize| i16::from_le_bytes([d[i], d[i + 1]]);
    let msg = match stream {
        Stream::ValveCommand => {
            let mode =
                ValveMode::from_raw(high_nibble).ok_or(violation("Mode", "reserved value"))?;
            let set_point = i16_at(2);
            if i16_at(4) != !set_point {
                return Err(PayloadError::InverseMismatch);
            }
            let supervisor =
                NodeState::from_raw(d[7]).ok_or(violation("SupervisorState", "reserved value"))?;
            check_valve_command(mode, set_point, d[6], supervisor)?;
            Message::ValveCommand(ValveCommand {
                mode,
                current_a: f64::from(set_point) * cfg.rated_current_a / FULL_SCALE,
                ttl_ms: d[6],
                supervisor,
            })
        }
        Stream::Sensor => {
            let angle = i16_at(2);
            let pressure = |raw: u16| (raw != PRESSURE_NA).then(|| f64::from(raw) * PA_PER_COUNT);
            Message::Sensor(SensorFrame {
                status: SensorStatus::from_nibble(high_nibble),
                angle_rad: (angle != ANGLE_INVALID)
                    .then(|| f64::from(angle) / ANGLE_COUNTS_PER_RAD),
                p1_pa: pressure(u16_at(4)),
                p2_pa: pressure(u16_at(6)),
            })
        }
        Stream::EStopButton
        | Stream::EStopOperator
        | Stream::EStopController
        | Stream::EStopJoint => {
            if high_nibble & 0b1110 != 0 {
                return Err(violation("Reserved", "bits 13..=15 must be zero").into());
            }
            let source =
                EStopSource::from_raw(d[2]).ok_or(violation("Source", "reserved value"))?;
            if estop_source(stream) != Some(source) {
                return Err(violation("Source", "does not match the frame's CAN ID").into());
            }
            let cause = EStopCause::from_raw(d[3]).ok_or(violation("Cause", "reserved value"))?;
            if d[4..].iter().any(|&b| b != 0) {
                return Err(violation("Reserved", "bytes 4..=7 must be zero").into());
            }
            Message::EStop(EStop {
                source,
                cause,
                engaged: high_nibble & 1 != 0,
            })
        }
        Stream::HeartbeatController | Stream::HeartbeatJoint => {
            if high_nibble & 0b1110 != 0 {
                return Err(violation("Reserved", "bits 13..=15 must be zero").into());
            }
            let state =
                NodeState::from_raw(d[2]).ok_or(violation("NodeState", "reserved value"))?;
            Message::Heartbeat(Heartbeat {
                node: if stream == Stream::HeartbeatController {
                    Node::Controller
                } else {
                    Node::Joint
                },
                state,
                fault: FaultCode(u16_at(3)),
                bad_crc_count: d[5],
                lost_count: d[6],
                sequence_error_count: d[7],
                error_passive: high_nibble & 1 != 0,
            })
        }
        Stream::EmergencyController | Stream::EmergencyJoint => {
            if high_nibble != 0 {
                return Err(violation("Reserved", "bits 12..=15 must be zero").into());
            }
            Message::Emergency(Emergency {
                node: if stream == Stream::EmergencyController {
                    Node::Controller
                } else {
                    Node::Joint
                },
                fault: FaultCode(u16_at(2)),
                data: [d[4], d[5], d[6], d[7]],
            })
        }
    };
    Ok((msg, counter))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ProtocolConfig {
        ProtocolConfig::new(2.0)
    }

    fn command(mode: ValveMode, current_a: f64) -> Message {
        Message::ValveCommand(ValveCommand {
            mode,
            current_a,
            ttl_ms: 3,
            supervisor: NodeState::Running,
        })
    }

    #[test]
    fn valve_command_layout() {
        let f = encode(&command(ValveMode::Active, 1.0), 5, &cfg()).unwrap();
        assert_eq!(f.id, 0x100);
        assert_eq!(f.len, 8);
        // 1.0 A of 2.0 A rated = 50 % = 8192 = 0x2000.
        assert_eq!(f.data[1], 0x15);
        assert_eq!(&f.data[2..], &[0x00, 0x20, 0xFF, 0xDF, 3, 3]);
        assert_eq!(f.data[0], crc::profile2(&f.data, 0x70));
    }

    #[test]
    fn sensor_layout_and_special_values() {
        let msg = Message::Sensor(SensorFrame {
            status: SensorStatus {
                deadman_latched: true,
                valve_fault: true,
                ..SensorStatus::default()
            },
            angle_rad: None,
            p1_pa: Some(21e6),
            p2_pa: None,
        });
        let f = encode(&msg, 0, &cfg()).unwrap();
        assert_eq!(f.data[1], 0x90);
        assert_eq!(&f.data[2..], &[0x00, 0x80, 0x08, 0x52, 0xFF, 0xFF]);
        assert_eq!(decode(f.view(), &cfg()).unwrap(), (msg, 0));
    }

    #[test]
    fn encode_rejects_what_it_cannot_represent() {
        let c = cfg();
        assert_eq!(
            encode(&command(ValveMode::Active, 0.0), 16, &c),
            Err(EncodeError::CounterOutOfRange(16))
        );
        assert_eq!(
            encode(&command(ValveMode::Active, f64::NAN), 0, &c),
            Err(EncodeError::NotFinite { signal: "SetPoint" })
        );
        assert_eq!(
            encode(&command(ValveMode::Active, 2.001), 0, &c),
            Err(EncodeError::OutOfRange { signal: "SetPoint" })
        );
        // Exactly ±100 % is allowed.
        assert!(encode(&command(ValveMode::Active, -2.0), 0, &c).is_ok());
        assert!(matches!(
            encode(&command(ValveMode::Disabled, 0.1), 0, &c),
            Err(EncodeError::InvalidValue {
                signal: "SetPoint",
                ..
            })
        ));
        let sensor = |angle_rad, p1_pa| {
            Message::Sensor(SensorFrame {
                status: SensorStatus::default(),
                angle_rad,
                p1_pa,
                p2_pa: None,
            })
        };
        assert_eq!(
            encode(&sensor(Some(f64::NAN), None), 0, &c),
            Err(EncodeError::NotFinite { signal: "Angle" })
        );
        assert_eq!(
            encode(&sensor(Some(3.27675), None), 0, &c),
            Err(EncodeError::OutOfRange { signal: "Angle" })
        );
        assert_eq!(
            encode(&sensor(None, Some(-600.0)), 0, &c),
            Err(EncodeError::OutOfRange { signal: "P1" })
        );
        assert_eq!(
            encode(&sensor(None, Some(65_534_600.0)), 0, &c),
            Err(EncodeError::OutOfRange { signal: "P1" })
        );
        // Values that round into range are accepted.
        assert!(encode(&sensor(Some(-3.27674), Some(-400.0)), 0, &c).is_ok());
    }

    #[test]
    fn active_needs_a_running_supervisor() {
        let msg = Message::ValveCommand(ValveCommand {
            mode: ValveMode::Active,
            current_a: 0.5,
            ttl_ms: 3,
            supervisor: NodeState::Fault,
        });
        assert!(matches!(
            encode(&msg, 0, &cfg()),
            Err(EncodeError::InvalidValue {
                signal: "SupervisorState",
                ..
            })
        ));
    }

    #[test]
    fn decode_rejects_content_errors_behind_valid_crc() {
        let c = cfg();
        let base = encode(&command(ValveMode::Active, 1.0), 3, &c).unwrap();
        let corrupt = |f: fn(&mut [u8; 8])| {
            let mut frame = base;
            f(&mut frame.data);
            frame.reseal(&c).unwrap();
            decode(frame.view(), &c)
        };
        assert_eq!(
            corrupt(|d| d[2] ^= 0x01),
            Err(DecodeError::InverseMismatch { id: 0x100 })
        );
        assert!(matches!(
            corrupt(|d| d[1] = 0x43),
            Err(DecodeError::InvalidValue { signal: "Mode", .. })
        ));
        assert!(matches!(
            corrupt(|d| d[6] = 0),
            Err(DecodeError::InvalidValue { signal: "Ttl", .. })
        ));
        assert!(matches!(
            corrupt(|d| d[7] = 8),
            Err(DecodeError::InvalidValue {
                signal: "SupervisorState",
                ..
            })
        ));
        assert!(matches!(
            // 0x4001 = +100.006 %, with a matching inverse.
            corrupt(|d| d[2..6].copy_from_slice(&[0x01, 0x40, 0xFE, 0xBF])),
            Err(DecodeError::InvalidValue {
                signal: "SetPoint",
                ..
            })
        ));
    }

    #[test]
    fn decode_rejects_estop_with_foreign_source_or_reserved_bytes() {
        let c = cfg();
        let msg = Message::EStop(EStop {
            source: EStopSource::JointNode,
            cause: EStopCause::CommandTimeout,
            engaged: true,
        });
        let base = encode(&msg, 9, &c).unwrap();
        assert_eq!(base.id, 0x013);
        let mut wrong_source = base;
        wrong_source.data[2] = EStopSource::Controller.raw();
        wrong_source.reseal(&c).unwrap();
        assert!(matches!(
            decode(wrong_source.view(), &c),
            Err(DecodeError::InvalidValue {
                signal: "Source",
                ..
            })
        ));
        let mut reserved = base;
        reserved.data[7] = 1;
        reserved.reseal(&c).unwrap();
        assert!(matches!(
            decode(reserved.view(), &c),
            Err(DecodeError::InvalidValue {
                signal: "Reserved",
                ..
            })
        ));
    }

    #[test]
    fn decode_checks_kind_id_and_length_first() {
        let c = cfg();
        let f = encode(&command(ValveMode::Disabled, 0.0), 0, &c).unwrap();
        let v = f.view();
        assert_eq!(
            decode(
                FrameView {
                    extended: true,
                    ..v
                },
                &c
            ),
            Err(DecodeError::Extended { id: 0x100 })
        );
        assert_eq!(
            decode(
                FrameView {
                    remote: true,
                    data: &[],
                    ..v
                },
                &c
            ),
            Err(DecodeError::Remote { id: 0x100 })
        );
        assert_eq!(
            decode(FrameView { id: 0x7FF, ..v }, &c),
            Err(DecodeError::UnknownId { id: 0x7FF })
        );
        assert_eq!(
            decode(
                FrameView {
                    data: &f.data[..7],
                    ..v
                },
                &c
            ),
            Err(DecodeError::BadLength { id: 0x100, len: 7 })
        );
        let short = RawFrame { len: 7, ..f };
        assert_eq!(short.payload().len(), 7);
        let long = RawFrame { len: 15, ..f };
        assert_eq!(decode(long.view(), &c), Ok(decode(v, &c).unwrap()));
    }

    #[test]
    fn reseal_rejects_unknown_id() {
        let mut f = RawFrame {
            id: 0x555,
            len: 8,
            data: [0; 8],
        };
        assert_eq!(f.reseal(&cfg()), Err(EncodeError::UnknownId(0x555)));
    }
}
