//! The rules over the streams of the joints on one bus (`docs/protocol.md`,
//! "Configuration" and "Joints"): every CAN ID 11-bit, unique and in
//! priority order; data ID lists that differ at every counter and keep the
//! CRC's error detection.

use super::{DataIdList, Invalid, MAX_STANDARD_ID};
use crate::e2e;
use crate::stream::Stream;

/// One stream of one joint, as the bus sees it.
#[derive(Clone, Copy, Debug)]
pub(super) struct Endpoint {
    /// The stream.
    pub stream: Stream,
    /// The joint's node id; `None` for a stream shared by all joints.
    pub node_id: Option<u8>,
    /// Its CAN ID (checked for 11 bits here).
    pub id: u32,
    /// Its data ID list.
    pub data_ids: DataIdList,
}

impl Endpoint {
    /// Whose stream this is, to follow a value or key in a reason.
    fn whose(&self) -> String {
        match self.node_id {
            Some(n) => format!(" of node id {n}"),
            None => " (shared by all joints)".to_owned(),
        }
    }

    /// Whether this stream belongs to a joint other than node id 1, whose
    /// values are derived rather than configured.
    fn derived(&self) -> bool {
        self.node_id.is_some_and(|n| n > 1)
    }
}

/// How a joint's IDs are derived, appended to a reason about one.
fn id_hint(endpoints: &[&Endpoint]) -> &'static str {
    if endpoints.iter().any(|e| e.derived()) {
        "; a per-node stream of node id n is at its [bus.ids] value + 0x10 x (n - 1)"
    } else {
        ""
    }
}

/// How a joint's data IDs are derived, appended to a reason about one.
fn data_id_hint(endpoints: &[&Endpoint]) -> &'static str {
    if endpoints.iter().any(|e| e.derived()) {
        "; a per-node stream of node id n uses its [bus.data_ids] list XOR (n - 1)"
    } else {
        ""
    }
}

/// The TOML key of a stream's CAN ID.
pub(super) const fn id_key(stream: Stream) -> &'static str {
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

/// Checks the ID rules, then the data ID rules, over `endpoints` (every
/// stream on one bus, each once); returns the first violation, reported
/// under the key of the later of two conflicting streams.
pub(super) fn check(endpoints: &[Endpoint]) -> Result<(), Invalid> {
    check_ids(endpoints)?;
    check_data_ids(endpoints)
}

fn check_ids(endpoints: &[Endpoint]) -> Result<(), Invalid> {
    for (i, a) in endpoints.iter().enumerate() {
        if a.id > u32::from(MAX_STANDARD_ID) {
            return Err(Invalid::new(
                id_key(a.stream),
                format!(
                    "0x{:X}{} is not a standard 11-bit ID (max 0x7FF){}",
                    a.id,
                    a.whose(),
                    id_hint(&[a])
                ),
            ));
        }
        if let Some(b) = endpoints[..i].iter().find(|b| b.id == a.id) {
            return Err(Invalid::new(
                id_key(a.stream),
                format!(
                    "0x{:03X}{} is already used by {}{}{}",
                    a.id,
                    a.whose(),
                    id_key(b.stream),
                    b.whose(),
                    id_hint(&[a, b])
                ),
            ));
        }
    }
    // E-stops must win arbitration against everything else, and the
    // 1 kHz control frames against the heartbeats, on every joint.
    let control = |s: Stream| matches!(s, Stream::ValveCommand | Stream::Sensor);
    let heartbeat = |s: Stream| matches!(s, Stream::HeartbeatController | Stream::HeartbeatJoint);
    for a in endpoints {
        for b in endpoints {
            let (sa, sb) = (a.stream, b.stream);
            let must_be_lower = (sa.is_estop() && !sb.is_estop()) || (control(sa) && heartbeat(sb));
            if must_be_lower && a.id >= b.id {
                return Err(Invalid::new(
                    id_key(sa),
                    format!(
                        "0x{:03X}{} must be lower (higher priority) than {}{} = 0x{:03X}{}",
                        a.id,
                        a.whose(),
                        id_key(sb),
                        b.whose(),
                        b.id,
                        id_hint(&[a, b])
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn check_data_ids(endpoints: &[Endpoint]) -> Result<(), Invalid> {
    for (i, a) in endpoints.iter().enumerate() {
        if let Some((counter, bit_a, bit_b)) = undetected_counter_flip(&a.data_ids) {
            return Err(Invalid::new(
                data_ids_key(a.stream),
                format!(
                    "with these data IDs{}, flipping frame bits {bit_a} and {bit_b} of a frame \
                     with counter {counter} passes the CRC undetected{}",
                    a.whose(),
                    data_id_hint(&[a])
                ),
            ));
        }
        for b in &endpoints[..i] {
            let (la, lb) = (&a.data_ids, &b.data_ids);
            if let Some(c) = (0..16).find(|&c| la[c] == lb[c]) {
                return Err(Invalid::new(
                    data_ids_key(a.stream),
                    format!(
                        "data ID 0x{:02X} at counter {c}{} equals that of {}{}; \
                         streams must differ at every counter, on every joint{}",
                        la[c],
                        a.whose(),
                        data_ids_key(b.stream),
                        b.whose(),
                        data_id_hint(&[a, b])
                    ),
                ));
            }
        }
    }
    Ok(())
}
