//! The rules a configuration must meet (`docs/protocol.md`,
//! "Configuration"): scalars in range, IDs unique and in priority order,
//! data IDs that keep the CRC's error detection, consistent timing.

use super::{DataIdList, MAX_STANDARD_ID, ProtocolConfig};
use crate::e2e;
use crate::stream::Stream;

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

/// The TOML key of a stream's CAN ID.
const fn id_key(stream: Stream) -> &'static str {
    match stream {
        Stream::EStopButton => "bus.ids.estop_button",
        Stream::EStopOperator => "bus.ids.estop_operator",
        Stream::EStopController => "bus.ids.estop_controller",
        Stream::EStopJoint => "bus.ids.estop_joint",
        Stream::EmergencyController => "bus.ids.emergency_controller",
        Stream::EmergencyJoint => "bus.ids.emergency_joint",
        Stream::ValveCommand => "bus.ids.valve_command",
        Stream::Sensor => "bus.ids.sensor",
        Stream::HeartbeatController => "bus.ids.heartbeat_controller",
        Stream::HeartbeatJoint => "bus.ids.heartbeat_joint",
    }
}

/// The TOML key of a stream's data ID list.
const fn data_ids_key(stream: Stream) -> &'static str {
    match stream {
        Stream::EStopButton => "bus.data_ids.estop_button",
        Stream::EStopOperator => "bus.data_ids.estop_operator",
        Stream::EStopController => "bus.data_ids.estop_controller",
        Stream::EStopJoint => "bus.data_ids.estop_joint",
        Stream::EmergencyController => "bus.data_ids.emergency_controller",
        Stream::EmergencyJoint => "bus.data_ids.emergency_joint",
        Stream::ValveCommand => "bus.data_ids.valve_command",
        Stream::Sensor => "bus.data_ids.sensor",
        Stream::HeartbeatController => "bus.data_ids.heartbeat_controller",
        Stream::HeartbeatJoint => "bus.data_ids.heartbeat_joint",
    }
}

/// The first 1- or 2-bit error touching the alive counter (bits 8..=11)
/// that passes the CRC with `list`, as (counter, bit, bit); equal bits mean a
/// single flip. Errors that leave the counter alone are always detected
/// (CRC-8/AUTOSAR has Hamming distance 4 at 64 bits). The CRC is affine, so
/// whether an error is detected does not depend on the payload: checking an
/// all-zero payload for every counter value covers all frames.
pub(super) fn undetected_counter_flip(list: &DataIdList) -> Option<(u8, u8, u8)> {
    let flip = |frame: &mut [u8; 8], bit: u8| frame[usize::from(bit / 8)] ^= 1 << (bit % 8);
    for counter in 0..16u8 {
        let mut frame = [0u8; 8];
        e2e::seal(&mut frame, counter, list);
        for bit_a in 8..12u8 {
            for bit_b in (0..64u8).filter(|&b| !(8..bit_a).contains(&b)) {
                let mut bad = frame;
                flip(&mut bad, bit_a);
                if bit_b != bit_a {
                    flip(&mut bad, bit_b);
                }
                if e2e::is_intact(&bad, list) {
                    return Some((counter, bit_a, bit_b));
                }
            }
        }
    }
    None
}

impl ProtocolConfig {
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
        if self.stray_interval_frames == 0 {
            return Err(Invalid::new(
                "bus.stray_interval_frames",
                "must be 1..=255 (0 would tolerate every frame out of sequence), got 0",
            ));
        }
        self.validate_ids()?;
        self.validate_data_ids()?;
        self.validate_timing()?;
        self.validate_window()
    }

    /// A counter step of `max_delta_counter` frames is a gap of as many
    /// periods: it must not exceed any cyclic stream's receive timeout, which
    /// would have expired anyway, and every step wider than needed accepts
    /// one more counter value of a stale replay as fresh.
    fn validate_window(&self) -> Result<(), Invalid> {
        let t = &self.timing;
        let streams = [
            ("sensor", t.sensor_timeout_us, t.sensor_period_us),
            ("valve command", t.valve_deadman_us, t.command_period_us),
            ("heartbeat", t.heartbeat_timeout_us, t.heartbeat_period_us),
        ];
        for (name, timeout, period) in streams {
            let widest = timeout / period;
            if u32::from(self.max_delta_counter) > widest {
                return Err(Invalid::new(
                    "bus.max_delta_counter",
                    format!(
                        "must be at most {widest}, the {name} timeout in periods \
                         ({timeout} us / {period} us): a longer gap is a timeout anyway, got {}",
                        self.max_delta_counter
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validate_ids(&self) -> Result<(), Invalid> {
        for (i, &a) in Stream::ALL.iter().enumerate() {
            let id = self.id(a);
            if id > MAX_STANDARD_ID {
                return Err(Invalid::new(
                    id_key(a),
                    format!("0x{id:X} is not a standard 11-bit ID (max 0x7FF)"),
                ));
            }
            if let Some(&b) = Stream::ALL[..i].iter().find(|&&b| self.id(b) == id) {
                return Err(Invalid::new(
                    id_key(a),
                    format!("0x{id:03X} is already used by {}", id_key(b)),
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
                        id_key(a),
                        format!(
                            "0x{:03X} must be lower (higher priority) than {} = 0x{:03X}",
                            self.id(a),
                            id_key(b),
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
                    data_ids_key(a),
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
                        data_ids_key(a),
                        format!(
                            "data ID 0x{:02X} at counter {c} equals that of {}; \
                             streams must differ at every counter",
                            la[c],
                            data_ids_key(b)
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
