//! `config/ehs.dbc`, parsed with `can-dbc`, describes exactly what the Rust
//! codec puts on the wire.

use std::collections::BTreeSet;

use can_dbc::{AttributeValue, ByteOrder, Dbc, MessageId, Signal, ValueDescription, ValueType};
use ehs_protocol::{
    EStopCause, EStopSource, FaultCode, NODE_IDS, NodeState, ProtocolConfig, Stream, ValveMode,
    decode, encode,
};

use crate::common::{self, close, expected_signals, message_name};

pub const DBC_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/ehs.dbc");

fn load(text: &str) -> Dbc {
    match Dbc::try_from(text) {
        Ok(dbc) => dbc,
        Err(e) => panic!("DBC does not parse: {e:?}"),
    }
}

fn dbc() -> Dbc {
    let text = std::fs::read_to_string(DBC_PATH).unwrap_or_else(|e| panic!("{DBC_PATH}: {e}"));
    load(&text)
}

/// Raw (unscaled, sign-extended) value of `signal` in `data`, from its start
/// bit, size, byte order and sign as a DBC defines them.
fn extract_raw(signal: &Signal, data: &[u8; 8]) -> i64 {
    let size = signal.size;
    assert!((1..=64).contains(&size), "{}: size {size}", signal.name);
    let mut raw: u64 = 0;
    match signal.byte_order {
        ByteOrder::LittleEndian => {
            // Start bit = LSB; bits ascend through the frame.
            for i in 0..size {
                let pos = signal.start_bit + i;
                let bit = (data[(pos / 8) as usize] >> (pos % 8)) & 1;
                raw |= u64::from(bit) << i;
            }
        }
        ByteOrder::BigEndian => {
            // Start bit = MSB in the sawtooth numbering; walk down within a
            // byte, then on to bit 7 of the next byte.
            let mut pos = signal.start_bit;
            for _ in 0..size {
                let bit = (data[(pos / 8) as usize] >> (pos % 8)) & 1;
                raw = raw << 1 | u64::from(bit);
                pos = if pos % 8 == 0 { pos + 15 } else { pos - 1 };
            }
        }
    }
    match signal.value_type {
        ValueType::Signed if size < 64 && raw >> (size - 1) & 1 == 1 => {
            (raw as i64) - (1i64 << size)
        }
        _ => raw as i64,
    }
}

/// Bit mask of the frame bits a signal occupies.
fn bit_mask(signal: &Signal) -> u64 {
    let mut frame = [0xFFu8; 8];
    let mut mask = 0;
    for bit in 0..64 {
        frame[bit / 8] ^= 1 << (bit % 8);
        let all = [0xFFu8; 8];
        if extract_raw(signal, &frame) != extract_raw(signal, &all) {
            mask |= 1 << bit;
        }
        frame[bit / 8] ^= 1 << (bit % 8);
    }
    mask
}

fn physical(signal: &Signal, raw: i64) -> f64 {
    raw as f64 * signal.factor + signal.offset
}

fn numeric(v: can_dbc::NumericValue) -> f64 {
    match v {
        can_dbc::NumericValue::Uint(u) => u as f64,
        can_dbc::NumericValue::Int(i) => i as f64,
        can_dbc::NumericValue::Double(d) => d,
    }
}

fn choices(dbc: &Dbc, id: MessageId, signal: &str) -> Vec<(i64, String)> {
    dbc.value_descriptions
        .iter()
        .filter_map(|vd| match vd {
            ValueDescription::Signal {
                message_id,
                name,
                value_descriptions,
            } if *message_id == id && name == signal => Some(value_descriptions),
            _ => None,
        })
        .flatten()
        .map(|d| (d.id, d.description.clone()))
        .collect()
}

fn int_attribute(dbc: &Dbc, id: MessageId, name: &str) -> Option<u64> {
    match dbc.resolved_message_attribute(id, name) {
        Some(AttributeValue::Uint(v)) => Some(*v),
        Some(AttributeValue::Int(v)) => u64::try_from(*v).ok(),
        Some(AttributeValue::Double(v)) => Some(*v as u64),
        _ => None,
    }
}

fn std_id(cfg: &ProtocolConfig, stream: Stream) -> MessageId {
    MessageId::Standard(cfg.id(stream))
}

#[test]
fn big_endian_extractor_matches_a_known_layout() {
    // Motorola 16-bit signal starting (MSB) at bit 7: bytes 0..2, big endian.
    let text = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\nBO_ 1 M: 8 A\n \
                SG_ X : 7|16@0- (1,0) [0|0] \"\" A\n SG_ Y : 19|4@0+ (1,0) [0|0] \"\" A\n";
    let dbc = load(text);
    let [x, y] = [0, 1].map(|i| dbc.messages[0].signals[i].clone());
    let data = [0x12, 0x34, 0b0000_1010, 0, 0, 0, 0, 0];
    assert_eq!(extract_raw(&x, &data), 0x1234);
    assert_eq!(extract_raw(&x, &[0xFF, 0xFE, 0, 0, 0, 0, 0, 0]), -2);
    assert_eq!(extract_raw(&y, &data), 0b1010);
    assert_eq!(bit_mask(&y), 0xF << 16);
}

/// The DBC name of joint `node_id`'s valve/joint node.
fn joint(node_id: u8) -> String {
    if node_id == 1 {
        "JOINT".to_owned()
    } else {
        format!("JOINT_N{node_id}")
    }
}

/// Every stream on a bus with all four joints, each once: (stream, node
/// id, that joint's config). Shared streams are listed with node id 1.
fn bus_streams() -> Vec<(Stream, u8, ProtocolConfig)> {
    NODE_IDS
        .flat_map(|n| {
            let cfg = common::node_cfg(n);
            Stream::ALL
                .into_iter()
                .filter(move |s| n == 1 || s.is_per_node())
                .map(move |s| (s, n, cfg))
        })
        .collect()
}

#[test]
fn dbc_lists_every_stream_of_every_node_with_its_id_sender_and_timing() {
    let dbc = dbc();
    let nodes: BTreeSet<_> = dbc.nodes.iter().map(|n| n.0.as_str()).collect();
    assert_eq!(
        nodes,
        BTreeSet::from([
            "EHSD",
            "JOINT",
            "JOINT_N2",
            "JOINT_N3",
            "JOINT_N4",
            "ESTOP_BUTTON",
            "EHSCTL"
        ])
    );
    let streams = bus_streams();
    assert_eq!(streams.len(), 2 + 8 * 4);
    assert_eq!(dbc.messages.len(), streams.len());
    for (stream, node_id, cfg) in streams {
        let id = std_id(&cfg, stream);
        let name = message_name(stream, node_id);
        let msg = dbc
            .messages
            .iter()
            .find(|m| m.id == id)
            .unwrap_or_else(|| panic!("{name} (0x{:03X}) missing", cfg.id(stream)));
        assert_eq!(msg.name, name);
        assert_eq!(msg.size, 8, "{name}");
        let sender = match stream {
            Stream::EStopButton => "ESTOP_BUTTON".to_owned(),
            Stream::EStopOperator => "EHSCTL".to_owned(),
            Stream::EStopController
            | Stream::EmergencyController
            | Stream::ValveCommand
            | Stream::HeartbeatController => "EHSD".to_owned(),
            _ => joint(node_id),
        };
        assert_eq!(msg.transmitter.as_deref(), Some(sender.as_str()), "{name}");
        // A joint's per-node stream goes to or comes from that joint only;
        // the shared e-stops go to every joint.
        let joints: BTreeSet<String> = msg
            .signals
            .iter()
            .flat_map(|s| s.receivers.iter().cloned())
            .chain(msg.transmitter.clone())
            .filter(|n| n.starts_with("JOINT"))
            .collect();
        let expected: BTreeSet<String> = if stream.is_per_node() {
            BTreeSet::from([joint(node_id)])
        } else {
            NODE_IDS.map(joint).collect()
        };
        assert_eq!(joints, expected, "{name} joints");

        let ms = |d: Option<core::time::Duration>| d.map(|d| d.as_millis() as u64);
        let cycle = if stream.is_estop() {
            Some(u64::from(cfg.timing.estop_period_us / 1000))
        } else {
            ms(cfg.period(stream))
        };
        assert_eq!(
            int_attribute(&dbc, id, "GenMsgCycleTime").filter(|&c| c != 0),
            cycle,
            "{name} GenMsgCycleTime"
        );
        assert_eq!(
            int_attribute(&dbc, id, "RxTimeoutMs").filter(|&c| c != 0),
            ms(cfg.timeout(stream)),
            "{name} RxTimeoutMs"
        );
        let data_ids = cfg
            .data_ids(stream)
            .iter()
            .map(|d| format!("0x{d:02X}"))
            .collect::<Vec<_>>()
            .join(",");
        assert_eq!(
            dbc.resolved_message_attribute(id, "E2EDataIDs"),
            Some(&AttributeValue::String(data_ids)),
            "{name} E2EDataIDs"
        );
        for signal in ["Crc", "Counter"] {
            assert!(
                dbc.signal_comment(id, signal)
                    .is_some_and(|c| !c.is_empty()),
                "{name}.{signal} has no comment"
            );
        }
        assert!(dbc.message_comment(id).is_some(), "{name} has no comment");
    }
}

/// The value table of `signal` in every message of `stream`, of every node.
fn assert_table(dbc: &Dbc, stream: Stream, signal: &str, expected: Vec<(i64, String)>) {
    let mut expected = expected;
    expected.sort();
    for (_, node_id, cfg) in bus_streams().into_iter().filter(|b| b.0 == stream) {
        let mut got = choices(dbc, std_id(&cfg, stream), signal);
        got.sort();
        assert_eq!(
            got,
            expected,
            "VAL_ of {}.{signal}",
            message_name(stream, node_id)
        );
    }
}

fn table<T: core::fmt::Debug + Copy>(all: &[T], raw: fn(T) -> u8) -> Vec<(i64, String)> {
    all.iter()
        .map(|&v| (i64::from(raw(v)), format!("{v:?}")))
        .collect()
}

#[test]
fn dbc_value_tables_match_the_rust_enums() {
    let dbc = dbc();
    let fault_codes: Vec<(i64, String)> = (0..=u16::MAX)
        .filter_map(|c| FaultCode(c).name().map(|n| (i64::from(c), n.to_owned())))
        .collect();
    assert!(fault_codes.len() > 10);
    assert_table(
        &dbc,
        Stream::ValveCommand,
        "Mode",
        table(ValveMode::ALL, ValveMode::raw),
    );
    let states = table(NodeState::ALL, NodeState::raw);
    assert_table(
        &dbc,
        Stream::ValveCommand,
        "SupervisorState",
        states.clone(),
    );
    for stream in [Stream::HeartbeatController, Stream::HeartbeatJoint] {
        assert_table(&dbc, stream, "NodeState", states.clone());
        assert_table(&dbc, stream, "FaultCode", fault_codes.clone());
    }
    for stream in [Stream::EmergencyController, Stream::EmergencyJoint] {
        assert_table(&dbc, stream, "FaultCode", fault_codes.clone());
    }
    for stream in Stream::ALL.into_iter().filter(|s| s.is_estop()) {
        assert_table(
            &dbc,
            stream,
            "Source",
            table(EStopSource::ALL, EStopSource::raw),
        );
        assert_table(
            &dbc,
            stream,
            "Cause",
            table(EStopCause::ALL, EStopCause::raw),
        );
    }
    assert_table(
        &dbc,
        Stream::Sensor,
        "Angle",
        vec![(-32768, "Invalid".into())],
    );
    for p in ["P1", "P2"] {
        assert_table(
            &dbc,
            Stream::Sensor,
            p,
            vec![(65535, "NotAvailable".into())],
        );
    }
}

/// Every frame the codec produces, for every node id, reads back, through
/// the DBC's signal definitions of that node's message, as the physical
/// values the codec decodes; no bit outside a DBC signal is set; values lie
/// within the DBC ranges unless they are a described special value.
#[test]
fn dbc_decodes_every_encoded_frame_to_the_same_physical_values() {
    let dbc = dbc();
    let mut messages = common::edge_cases();
    messages.extend(common::draw(common::any_message(), 500));
    let mut checked = 0;
    for (n, original) in messages.iter().enumerate() {
        let counter = (n % 16) as u8;
        let node_id = (n % 4) as u8 + 1;
        let cfg = common::node_cfg(node_id);
        let frame = encode(original, counter, &cfg).unwrap_or_else(|e| panic!("{e}"));
        let (msg, _) = decode(&frame, &cfg).unwrap_or_else(|e| panic!("{e}"));
        let id = MessageId::Standard(frame.id.as_raw());
        let dbc_msg = dbc
            .messages
            .iter()
            .find(|m| m.id == id)
            .unwrap_or_else(|| panic!("0x{:03X} not in DBC", frame.id.as_raw()));
        assert_eq!(dbc_msg.name, message_name(msg.stream(), node_id));
        let expected = expected_signals(&msg, counter, frame.data[0], cfg.rated_current_a);
        assert_eq!(
            dbc_msg
                .signals
                .iter()
                .map(|s| s.name.as_str())
                .collect::<BTreeSet<_>>(),
            expected.iter().map(|e| e.signal).collect::<BTreeSet<_>>(),
            "signals of {}",
            dbc_msg.name
        );
        let mut covered = 0u64;
        for exp in &expected {
            let signal = dbc_msg
                .signals
                .iter()
                .find(|s| s.name == exp.signal)
                .unwrap_or_else(|| panic!("no signal {}", exp.signal));
            covered |= bit_mask(signal);
            let raw = extract_raw(signal, &frame.data);
            let value = physical(signal, raw);
            assert!(
                close(value, exp.value),
                "{}.{}: DBC reads {value}, codec has {} ({msg:?})",
                dbc_msg.name,
                exp.signal,
                exp.value
            );
            let described = choices(&dbc, id, exp.signal)
                .into_iter()
                .find(|(v, _)| *v == raw)
                .map(|(_, d)| d);
            if exp.choice.is_some() {
                assert_eq!(described, exp.choice, "{}.{}", dbc_msg.name, exp.signal);
            }
            let (min, max) = (numeric(signal.min), numeric(signal.max));
            assert!(
                described.is_some() || (min - 1e-9 <= value && value <= max + 1e-9),
                "{}.{} = {value} outside [{min}, {max}]",
                dbc_msg.name,
                exp.signal
            );
            checked += 1;
        }
        let data = u64::from_le_bytes(frame.data);
        assert_eq!(
            data & !covered,
            0,
            "{}: bits outside any DBC signal are set",
            dbc_msg.name
        );
    }
    assert!(checked > 3000, "only {checked} signal values checked");
}
