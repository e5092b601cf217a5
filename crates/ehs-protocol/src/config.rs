//! Bus configuration: CAN IDs, E2E data ID lists, scaling and timing.
//!
//! This is the daemon's TOML `[bus]` section. Every key except
//! `rated_current_a` has a documented default; unknown keys are rejected.

use core::time::Duration;

use serde::{Deserialize, Serialize};

use crate::crc;

/// Largest standard (11-bit) CAN identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// One E2E-protected message stream: one CAN ID, one transmitter, one alive
/// counter sequence and one data ID list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stream {
    /// E-stop from the external button node.
    EStopButton,
    /// E-stop from the operator tool `ehsctl`.
    EStopOperator,
    /// E-stop from the controller `ehsd`.
    EStopController,
    /// E-stop from the valve/joint node.
    EStopJoint,
    /// Fault events from the controller.
    EmergencyController,
    /// Fault events from the joint node.
    EmergencyJoint,
    /// Valve commands, controller -> joint node.
    ValveCommand,
    /// Sensor frames, joint node -> controller.
    Sensor,
    /// Controller heartbeat.
    HeartbeatController,
    /// Joint node heartbeat.
    HeartbeatJoint,
}

impl Stream {
    /// Every stream, in default-ID (priority) order.
    pub const ALL: [Self; 10] = [
        Self::EStopButton,
        Self::EStopOperator,
        Self::EStopController,
        Self::EStopJoint,
        Self::EmergencyController,
        Self::EmergencyJoint,
        Self::ValveCommand,
        Self::Sensor,
        Self::HeartbeatController,
        Self::HeartbeatJoint,
    ];

    /// The message name used in `config/ehs.dbc` and in logs.
    pub const fn name(self) -> &'static str {
        match self {
            Self::EStopButton => "EStopButton",
            Self::EStopOperator => "EStopOperator",
            Self::EStopController => "EStopController",
            Self::EStopJoint => "EStopJoint",
            Self::EmergencyController => "EmergencyController",
            Self::EmergencyJoint => "EmergencyJoint",
            Self::ValveCommand => "ValveCommand",
            Self::Sensor => "Sensor",
            Self::HeartbeatController => "HeartbeatController",
            Self::HeartbeatJoint => "HeartbeatJoint",
        }
    }

    /// Whether this is one of the e-stop streams.
    pub const fn is_estop(self) -> bool {
        matches!(
            self,
            Self::EStopButton | Self::EStopOperator | Self::EStopController | Self::EStopJoint
        )
    }

    const fn id_key(self) -> &'static str {
        match self {
            Self::EStopButton => "bus.ids.estop_button",
            Self::EStopOperator => "bus.ids.estop_operator",
            Self::EStopController => "bus.ids.estop_controller",
            Self::EStopJoint => "bus.ids.estop_joint",
            Self::EmergencyController => "bus.ids.emergency_controller",
            Self::EmergencyJoint => "bus.ids.emergency_joint",
            Self::ValveCommand => "bus.ids.valve_command",
            Self::Sensor => "bus.ids.sensor",
            Self::HeartbeatController => "bus.ids.heartbeat_controller",
            Self::HeartbeatJoint => "bus.ids.heartbeat_joint",
        }
    }

    const fn data_ids_key(self) -> &'static str {
        match self {
            Self::EStopButton => "bus.data_ids.estop_button",
            Self::EStopOperator => "bus.data_ids.estop_operator",
            Self::EStopController => "bus.data_ids.estop_controller",
            Self::EStopJoint => "bus.data_ids.estop_joint",
            Self::EmergencyController => "bus.data_ids.emergency_controller",
            Self::EmergencyJoint => "bus.data_ids.emergency_joint",
            Self::ValveCommand => "bus.data_ids.valve_command",
            Self::Sensor => "bus.data_ids.sensor",
            Self::HeartbeatController => "bus.data_ids.heartbeat_controller",
            Self::HeartbeatJoint => "bus.data_ids.heartbeat_joint",
        }
    }
}

/// Standard CAN IDs of the streams (`[bus.ids]`). Lower ID = higher priority.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MessageIds {
    /// Default 0x010.
    pub estop_button: u16,
    /// Default 0x011.
    pub estop_operator: u16,
    /// Default 0x012.
    pub estop_controller: u16,
    /// Default 0x013.
    pub estop_joint: u16,
    /// Default 0x081.
    pub emergency_controller: u16,
    /// Default 0x082.
    pub emergency_joint: u16,
    /// Default 0x100.
    pub valve_command: u16,
    /// Default 0x101.
    pub sensor: u16,
    /// Default 0x701.
    pub heartbeat_controller: u16,
    /// Default 0x702.
    pub heartbeat_joint: u16,
}

impl Default for MessageIds {
    fn default() -> Self {
        Self {
            estop_button: 0x010,
            estop_operator: 0x011,
            estop_controller: 0x012,
            estop_joint: 0x013,
            emergency_controller: 0x081,
            emergency_joint: 0x082,
            valve_command: 0x100,
            sensor: 0x101,
            heartbeat_controller: 0x701,
            heartbeat_joint: 0x702,
        }
    }
}

/// A data ID list: entry `c` is appended to the CRC input of a frame whose
/// alive counter is `c`.
pub type DataIdList = [u8; 16];

/// E2E Profile 2 data ID lists of the streams (`[bus.data_ids]`).
///
/// Defaults: one data ID per stream at every counter, 0x10 (estop_button)
/// through 0xA0 (heartbeat_joint) in field order. A constant list keeps the
/// CRC's Hamming distance 4: a flipped counter bit then does not also change
/// the data ID, so every 1-, 2- and 3-bit error is detected. Lists that vary
/// with the counter are allowed if they still catch every 1- and 2-bit
/// error (checked by `validate`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataIds {
    /// Default 0x10 at every counter.
    pub estop_button: DataIdList,
    /// Default 0x20 at every counter.
    pub estop_operator: DataIdList,
    /// Default 0x30 at every counter.
    pub estop_controller: DataIdList,
    /// Default 0x40 at every counter.
    pub estop_joint: DataIdList,
    /// Default 0x50 at every counter.
    pub emergency_controller: DataIdList,
    /// Default 0x60 at every counter.
    pub emergency_joint: DataIdList,
    /// Default 0x70 at every counter.
    pub valve_command: DataIdList,
    /// Default 0x80 at every counter.
    pub sensor: DataIdList,
    /// Default 0x90 at every counter.
    pub heartbeat_controller: DataIdList,
    /// Default 0xA0 at every counter.
    pub heartbeat_joint: DataIdList,
}

impl Default for DataIds {
    fn default() -> Self {
        Self {
            estop_button: [0x10; 16],
            estop_operator: [0x20; 16],
            estop_controller: [0x30; 16],
            estop_joint: [0x40; 16],
            emergency_controller: [0x50; 16],
            emergency_joint: [0x60; 16],
            valve_command: [0x70; 16],
            sensor: [0x80; 16],
            heartbeat_controller: [0x90; 16],
            heartbeat_joint: [0xA0; 16],
        }
    }
}

/// Periods and timeouts (`[bus.timing]`), all in microseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Timing {
    /// Sensor frame period. Default 1000 (1 kHz).
    pub sensor_period_us: u32,
    /// The controller faults when no usable sensor frame arrived for this
    /// long. Default 3000.
    pub sensor_timeout_us: u32,
    /// Valve command period. Default 1000 (1 kHz).
    pub command_period_us: u32,
    /// The joint node goes fail-safe and latches its deadman when no usable
    /// command arrived for this long; also the TTL the controller sends.
    /// Whole milliseconds, 1..=255 ms. Default 3000.
    pub valve_deadman_us: u32,
    /// Heartbeat period of every node. Default 20000.
    pub heartbeat_period_us: u32,
    /// A peer whose heartbeat is missing this long is lost. Default 100000.
    pub heartbeat_timeout_us: u32,
    /// Extra copies of an e-stop frame sent after the first. Default 2.
    pub estop_repeats: u8,
    /// Spacing of those copies. Default 1000.
    pub estop_repeat_interval_us: u32,
    /// Period of e-stop frames while engaged. Default 20000.
    pub estop_period_us: u32,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            sensor_period_us: 1_000,
            sensor_timeout_us: 3_000,
            command_period_us: 1_000,
            valve_deadman_us: 3_000,
            heartbeat_period_us: 20_000,
            heartbeat_timeout_us: 100_000,
            estop_repeats: 2,
            estop_repeat_interval_us: 1_000,
            estop_period_us: 20_000,
        }
    }
}

const fn default_max_delta_counter() -> u8 {
    3
}

const fn default_resync_frames() -> u8 {
    2
}

/// The protocol configuration (the daemon's `[bus]` section).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolConfig {
    /// Rated valve coil current, A: the set point 16384 = 100 % of this.
    /// Required (no default): it must match the valve node's own setting.
    pub rated_current_a: f64,
    /// Largest accepted alive-counter step (AUTOSAR MaxDeltaCounter): steps
    /// 2..=this are `OkSomeLost`, larger ones `WrongSequence`. 1..=14,
    /// default 3 (up to 2 lost frames in a row).
    #[serde(default = "default_max_delta_counter")]
    pub max_delta_counter: u8,
    /// In-sequence frames needed after a `WrongSequence` before a stream is
    /// trusted again. 0..=15, default 2.
    #[serde(default = "default_resync_frames")]
    pub resync_frames: u8,
    /// CAN IDs.
    #[serde(default)]
    pub ids: MessageIds,
    /// E2E data ID lists.
    #[serde(default)]
    pub data_ids: DataIds,
    /// Periods and timeouts.
    #[serde(default)]
    pub timing: Timing,
}

/// A rejected configuration value: which key and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct Invalid {
    /// Dotted TOML key, e.g. `bus.ids.sensor`.
    pub key: &'static str,
    /// One-line reason.
    pub reason: String,
}

impl Invalid {
    fn new(key: &'static str, reason: impl Into<String>) -> Self {
        Self {
            key,
            reason: reason.into(),
        }
    }
}

/// The first 1- or 2-bit error touching the alive counter (bits 8..=11)
/// that passes the CRC with `list`, as (counter, bit, bit); equal bits mean a
/// single flip. Errors that leave the counter alone are always detected
/// (CRC-8/AUTOSAR has Hamming distance 4 at 64 bits). The CRC is affine, so
/// whether an error is detected does not depend on the payload: checking an
/// all-zero payload for every counter value covers all frames.
fn undetected_counter_flip(list: &DataIdList) -> Option<(u8, u8, u8)> {
    let flip = |frame: &mut [u8; 8], bit: u8| frame[usize::from(bit / 8)] ^= 1 << (bit % 8);
    for counter in 0..16u8 {
        let mut frame = [0u8; 8];
        frame[1] = counter;
        frame[0] = crc::profile2(&frame, list[usize::from(counter)]);
        for bit_a in 8..12u8 {
            for bit_b in (0..64u8).filter(|&b| !(8..bit_a).contains(&b)) {
                let mut bad = frame;
                flip(&mut bad, bit_a);
                if bit_b != bit_a {
                    flip(&mut bad, bit_b);
                }
                if crc::profile2(&bad, list[usize::from(bad[1] & 0x0F)]) == bad[0] {
                    return Some((counter, bit_a, bit_b));
                }
            }
        }
    }
    None
}

impl ProtocolConfig {
    /// All defaults, with the given rated valve current (A).
    pub fn new(rated_current_a: f64) -> Self {
        Self {
            rated_current_a,
            max_delta_counter: default_max_delta_counter(),
            resync_frames: default_resync_frames(),
            ids: MessageIds::default(),
            data_ids: DataIds::default(),
            timing: Timing::default(),
        }
    }

    /// CAN ID of a stream.
    pub fn id(&self, stream: Stream) -> u16 {
        let ids = &self.ids;
        match stream {
            Stream::EStopButton => ids.estop_button,
            Stream::EStopOperator => ids.estop_operator,
            Stream::EStopController => ids.estop_controller,
            Stream::EStopJoint => ids.estop_joint,
            Stream::EmergencyController => ids.emergency_controller,
            Stream::EmergencyJoint => ids.emergency_joint,
            Stream::ValveCommand => ids.valve_command,
            Stream::Sensor => ids.sensor,
            Stream::HeartbeatController => ids.heartbeat_controller,
            Stream::HeartbeatJoint => ids.heartbeat_joint,
        }
    }

    /// Data ID list of a stream.
    pub fn data_ids(&self, stream: Stream) -> &DataIdList {
        let d = &self.data_ids;
        match stream {
            Stream::EStopButton => &d.estop_button,
            Stream::EStopOperator => &d.estop_operator,
            Stream::EStopController => &d.estop_controller,
            Stream::EStopJoint => &d.estop_joint,
            Stream::EmergencyController => &d.emergency_controller,
            Stream::EmergencyJoint => &d.emergency_joint,
            Stream::ValveCommand => &d.valve_command,
            Stream::Sensor => &d.sensor,
            Stream::HeartbeatController => &d.heartbeat_controller,
            Stream::HeartbeatJoint => &d.heartbeat_joint,
        }
    }

    /// The stream a standard CAN ID belongs to, if any.
    pub fn stream_of(&self, id: u32) -> Option<Stream> {
        Stream::ALL
            .into_iter()
            .find(|&s| u32::from(self.id(s)) == id)
    }

    /// Transmit period of a cyclic stream; `None` for event streams
    /// (e-stop, emergency).
    pub fn period(&self, stream: Stream) -> Option<Duration> {
        let t = &self.timing;
        let us = match stream {
            Stream::ValveCommand => t.command_period_us,
            Stream::Sensor => t.sensor_period_us,
            Stream::HeartbeatController | Stream::HeartbeatJoint => t.heartbeat_period_us,
            _ => return None,
        };
        Some(Duration::from_micros(u64::from(us)))
    }

    /// Receive timeout of a cyclic stream (sensor timeout, valve deadman,
    /// heartbeat timeout); `None` for event streams.
    pub fn timeout(&self, stream: Stream) -> Option<Duration> {
        let t = &self.timing;
        let us = match stream {
            Stream::ValveCommand => t.valve_deadman_us,
            Stream::Sensor => t.sensor_timeout_us,
            Stream::HeartbeatController | Stream::HeartbeatJoint => t.heartbeat_timeout_us,
            _ => return None,
        };
        Some(Duration::from_micros(u64::from(us)))
    }

    /// The time-to-live the controller puts in every valve command: the
    /// valve deadman in ms, clamped to 1..=255 (exact once `validate` passed).
    pub fn command_ttl_ms(&self) -> u8 {
        let ms = (self.timing.valve_deadman_us / 1000).clamp(1, 255);
        u8::try_from(ms).unwrap_or(u8::MAX)
    }

    /// Checks every rule of `docs/protocol.md` ("Configuration") and
    /// returns the first violation.
    pub fn validate(&self) -> Result<(), Invalid> {
        if !(self.rated_current_a.is_finite() && self.rated_current_a > 0.0) {
            return Err(Invalid::new(
                "bus.rated_current_a",
                format!("must be finite and > 0 A, got {}", self.rated_current_a),
            ));
        }
        if !(1..=14).contains(&self.max_delta_counter) {
            return Err(Invalid::new(
                "bus.max_delta_counter",
                format!("must be 1..=14, got {}", self.max_delta_counter),
            ));
        }
        if self.resync_frames > 15 {
            return Err(Invalid::new(
                "bus.resync_frames",
                format!("must be 0..=15, got {}", self.resync_frames),
            ));
        }
        self.validate_ids()?;
        self.validate_data_ids()?;
        self.validate_timing()
    }

    fn validate_ids(&self) -> Result<(), Invalid> {
        for (i, &a) in Stream::ALL.iter().enumerate() {
            let id = self.id(a);
            if id > MAX_STANDARD_ID {
                return Err(Invalid::new(
                    a.id_key(),
                    format!("0x{id:X} is not a standard 11-bit ID (max 0x7FF)"),
                ));
            }
            if let Some(&b) = Stream::ALL[..i].iter().find(|&&b| self.id(b) == id) {
                return Err(Invalid::new(
                    a.id_key(),
                    format!("0x{id:03X} is already used by {}", b.id_key()),
                ));
            }
        }
        // E-stops must win arbitration against everything else, and the
        // 1 kHz control frames against the heartbeats.
        for a in Stream::ALL {
            for b in Stream::ALL {
                let control = |s: Stream| matches!(s, Stream::ValveCommand | Stream::Sensor);
                let heartbeat =
                    |s: Stream| matches!(s, Stream::HeartbeatController | Stream::HeartbeatJoint);
                let must_be_lower = (a.is_estop() && !b.is_estop()) || (control(a) && heartbeat(b));
                if must_be_lower && self.id(a) >= self.id(b) {
                    return Err(Invalid::new(
                        a.id_key(),
                        format!(
                            "0x{:03X} must be lower (higher priority) than {} = 0x{:03X}",
                            self.id(a),
                            b.id_key(),
                            self.id(b)
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_data_ids(&self) -> Result<(), Invalid> {
        for (i, &a) in Stream::ALL.iter().enumerate() {
            if let Some((counter, bit_a, bit_b)) = undetected_counter_flip(self.data_ids(a)) {
                return Err(Invalid::new(
                    a.data_ids_key(),
                    format!(
                        "with these data IDs, flipping frame bits {bit_a} and {bit_b} of a frame \
                         with counter {counter} passes the CRC undetected"
                    ),
                ));
            }
            for &b in &Stream::ALL[..i] {
                let (la, lb) = (self.data_ids(a), self.data_ids(b));
                if let Some(c) = (0..16).find(|&c| la[c] == lb[c]) {
                    return Err(Invalid::new(
                        a.data_ids_key(),
                        format!(
                            "data ID 0x{:02X} at counter {c} equals that of {}; \
                             streams must differ at every counter",
                            la[c],
                            b.data_ids_key()
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_timing(&self) -> Result<(), Invalid> {
        let t = &self.timing;
        let nonzero = [
            ("bus.timing.sensor_period_us", t.sensor_period_us),
            ("bus.timing.sensor_timeout_us", t.sensor_timeout_us),
            ("bus.timing.command_period_us", t.command_period_us),
            ("bus.timing.valve_deadman_us", t.valve_deadman_us),
            ("bus.timing.heartbeat_period_us", t.heartbeat_period_us),
            ("bus.timing.heartbeat_timeout_us", t.heartbeat_timeout_us),
            (
                "bus.timing.estop_repeat_interval_us",
                t.estop_repeat_interval_us,
            ),
            ("bus.timing.estop_period_us", t.estop_period_us),
        ];
        if let Some(&(key, _)) = nonzero.iter().find(|(_, v)| *v == 0) {
            return Err(Invalid::new(key, "must be > 0"));
        }
        let pairs = [
            (
                "bus.timing.sensor_timeout_us",
                t.sensor_timeout_us,
                "bus.timing.sensor_period_us",
                t.sensor_period_us,
            ),
            (
                "bus.timing.valve_deadman_us",
                t.valve_deadman_us,
                "bus.timing.command_period_us",
                t.command_period_us,
            ),
            (
                "bus.timing.heartbeat_timeout_us",
                t.heartbeat_timeout_us,
                "bus.timing.heartbeat_period_us",
                t.heartbeat_period_us,
            ),
        ];
        for (key, timeout, period_key, period) in pairs {
            if timeout <= period {
                return Err(Invalid::new(
                    key,
                    format!("{timeout} us must exceed {period_key} = {period} us"),
                ));
            }
            // 16 lost frames alias to an in-sequence counter; only the
            // timeout can catch them, so it must expire first.
            if u64::from(timeout) >= 16 * u64::from(period) {
                return Err(Invalid::new(
                    key,
                    format!(
                        "{timeout} us must be shorter than 16 x {period_key} = {} us \
                         (the alive counter cannot see 16 lost frames)",
                        16 * u64::from(period)
                    ),
                ));
            }
        }
        if t.valve_deadman_us % 1000 != 0 || t.valve_deadman_us > 255_000 {
            return Err(Invalid::new(
                "bus.timing.valve_deadman_us",
                format!(
                    "{} us must be a whole number of ms up to 255 ms (sent as the TTL byte)",
                    t.valve_deadman_us
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ProtocolConfig {
        ProtocolConfig::new(1.5)
    }

    #[test]
    fn defaults_are_valid() {
        assert_eq!(cfg().validate(), Ok(()));
        assert_eq!(cfg().command_ttl_ms(), 3);
        assert_eq!(
            cfg().timeout(Stream::Sensor),
            Some(Duration::from_millis(3))
        );
        assert_eq!(cfg().period(Stream::EStopJoint), None);
    }

    #[test]
    fn stream_of_finds_every_default_id_and_nothing_else() {
        let c = cfg();
        for s in Stream::ALL {
            assert_eq!(c.stream_of(u32::from(c.id(s))), Some(s));
        }
        assert_eq!(c.stream_of(0x555), None);
        assert_eq!(c.stream_of(0x1000_0010), None);
    }

    fn rejected(c: &ProtocolConfig) -> &'static str {
        match c.validate() {
            Err(e) => e.key,
            Ok(()) => panic!("config was accepted: {c:?}"),
        }
    }

    #[test]
    fn rejects_bad_scalars() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let mut c = cfg();
            c.rated_current_a = bad;
            assert_eq!(rejected(&c), "bus.rated_current_a");
        }
        for bad in [0, 15] {
            let mut c = cfg();
            c.max_delta_counter = bad;
            assert_eq!(rejected(&c), "bus.max_delta_counter");
        }
        let mut c = cfg();
        c.resync_frames = 16;
        assert_eq!(rejected(&c), "bus.resync_frames");
    }

    #[test]
    fn rejects_id_above_11_bits() {
        let mut c = cfg();
        c.ids.heartbeat_joint = 0x800;
        assert_eq!(rejected(&c), "bus.ids.heartbeat_joint");
    }

    #[test]
    fn rejects_duplicate_id_naming_both_keys() {
        let mut c = cfg();
        c.ids.sensor = c.ids.valve_command;
        let e = c.validate().unwrap_err();
        assert_eq!(e.key, "bus.ids.sensor");
        assert!(e.reason.contains("bus.ids.valve_command"), "{e}");
    }

    #[test]
    fn rejects_estop_that_loses_arbitration() {
        let mut c = cfg();
        c.ids.estop_joint = 0x200; // above valve_command 0x100
        assert_eq!(rejected(&c), "bus.ids.estop_joint");
        let mut c = cfg();
        c.ids.heartbeat_controller = 0x0FF; // above e-stops, below control
        assert_eq!(rejected(&c), "bus.ids.valve_command");
    }

    #[test]
    fn rejects_shared_data_id_at_any_counter() {
        let mut c = cfg();
        c.data_ids.valve_command = core::array::from_fn(|i| 0xB0 + i as u8);
        c.data_ids.sensor = [0xC7; 16];
        assert_eq!(
            c.validate(),
            Ok(()),
            "a consecutive list keeps 2-bit detection"
        );
        // Equal to valve_command at counter 7 only.
        c.data_ids.sensor = [0xB7; 16];
        let e = c.validate().unwrap_err();
        assert_eq!(e.key, "bus.data_ids.sensor");
        assert!(e.reason.contains("at counter 7"), "{e}");
        assert!(e.reason.contains("bus.data_ids.valve_command"), "{e}");
    }

    #[test]
    fn rejects_data_ids_that_hide_a_two_bit_error() {
        // Alternating 0xC0/0xC3: flipping counter bit 0 also flips data ID
        // bits 0 and 1, which one more flip elsewhere can cancel.
        let mut c = cfg();
        c.data_ids.sensor = core::array::from_fn(|i| if i % 2 == 0 { 0xC0 } else { 0xC3 });
        let e = c.validate().unwrap_err();
        assert_eq!(e.key, "bus.data_ids.sensor");
        assert!(e.reason.contains("passes the CRC undetected"), "{e}");
        assert_eq!(
            undetected_counter_flip(&c.data_ids.sensor),
            Some((0, 8, 38))
        );
        assert_eq!(undetected_counter_flip(&[0x42; 16]), None);
    }

    type TimingCase = (fn(&mut Timing), &'static str);

    #[test]
    fn rejects_bad_timing() {
        let cases: [TimingCase; 8] = [
            (|t| t.sensor_period_us = 0, "bus.timing.sensor_period_us"),
            (|t| t.estop_period_us = 0, "bus.timing.estop_period_us"),
            (
                |t| t.sensor_timeout_us = 1000,
                "bus.timing.sensor_timeout_us",
            ),
            (|t| t.valve_deadman_us = 500, "bus.timing.valve_deadman_us"),
            (
                |t| t.heartbeat_timeout_us = 20_000,
                "bus.timing.heartbeat_timeout_us",
            ),
            (
                |t| t.sensor_timeout_us = 16_000,
                "bus.timing.sensor_timeout_us",
            ),
            (
                |t| t.valve_deadman_us = 2_500,
                "bus.timing.valve_deadman_us",
            ),
            (
                |t| {
                    t.command_period_us = 20_000;
                    t.valve_deadman_us = 256_000;
                },
                "bus.timing.valve_deadman_us",
            ),
        ];
        for (mutate, key) in cases {
            let mut c = cfg();
            mutate(&mut c.timing);
            assert_eq!(rejected(&c), key);
        }
    }
}
