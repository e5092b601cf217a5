//! Cross-check with a third-party implementation: Python `cantools` decodes
//! every encoded frame type of every node id through `config/ehs.dbc`, and
//! the interleaved traffic of two joints, and verifies the E2E Profile 2
//! CRC. Missing python3 or cantools fails the test.

use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};

use ehs_protocol::{
    Classification, Heartbeat, Message, NODE_IDS, Node, NodeState, ProtocolConfig, Receiver,
    SensorFrame, SensorStatus, Stream, ValveCommand, ValveMode, decode, encode,
};
use serde_json::{Value, json};

use crate::common::{self, expected_signals, message_name};
use crate::dbc::DBC_PATH;

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/cantools_check.py");
const INSTALL: &str = "install Python 3 and cantools (`pip install cantools`)";

/// `original` encoded with `counter` for joint `node_id`, as the JSON that
/// `cantools_check.py` checks: DBC name, ID, data, data ID and the values.
fn frame_json(original: &Message, counter: u8, node_id: u8, cfg: &ProtocolConfig) -> Value {
    let frame = encode(original, counter, cfg).unwrap_or_else(|e| panic!("{e}"));
    let (msg, _) = decode(&frame, cfg).unwrap_or_else(|e| panic!("{e}"));
    let stream = msg.stream();
    let expected = expected_signals(&msg, counter, frame.data[0], cfg.rated_current_a);
    let signals: serde_json::Map<_, _> = expected
        .iter()
        .map(|e| (e.signal.to_owned(), json!(e.value)))
        .collect();
    let choices: serde_json::Map<_, _> = expected
        .iter()
        .filter_map(|e| Some((e.signal.to_owned(), json!(e.choice.as_ref()?))))
        .collect();
    json!({
        "name": message_name(stream, node_id),
        "id": frame.id.as_raw(),
        "data": frame.data.iter().map(|b| format!("{b:02x}")).collect::<String>(),
        "data_id": cfg.data_ids(stream)[usize::from(counter)],
        "signals": signals,
        "choices": choices,
    })
}

fn python(args: &[&str], stdin: Option<&Path>) -> Output {
    let mut command = Command::new("python3");
    command.args(args);
    if let Some(path) = stdin {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        command.stdin(Stdio::from(file));
    }
    command
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}): {INSTALL}"))
}

fn scratch(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

/// Runs `cantools_check.py` on `frames`; panics unless every check passed.
fn check_with_cantools(name: &str, frames: &[Value]) {
    let input = json!({ "dbc": DBC_PATH, "frames": frames });
    let path = scratch(name);
    std::fs::write(&path, input.to_string()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let output = python(&[SCRIPT, path.to_str().expect("utf-8 path")], None);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "cantools check failed ({}):\n{stdout}\n{stderr}\nIf cantools is missing: {INSTALL}",
        output.status
    );
    let summary = format!("cantools: {} frames checked, 0 mismatches", frames.len());
    assert!(
        stdout.contains(&summary),
        "unexpected output:\n{stdout}\n{stderr}"
    );
}

#[test]
fn cantools_decodes_every_frame_type_of_every_node_and_accepts_its_crc() {
    let mut messages = common::edge_cases();
    messages.extend(common::draw(common::any_message(), 300));
    let mut frames = Vec::new();
    for node_id in NODE_IDS {
        let cfg = common::node_cfg(node_id);
        for (n, original) in messages.iter().enumerate() {
            let counter = ((n + usize::from(node_id)) % 16) as u8;
            frames.push(frame_json(original, counter, node_id, &cfg));
        }
    }
    check_with_cantools("ehs_protocol_cantools.json", &frames);
}

/// What joint `node_id` (1 or 2) puts on the bus in control cycle `k`, with
/// values that differ between the joints.
fn cycle(node_id: u8, k: u32) -> Vec<Message> {
    let sign = if node_id == 1 { 1.0 } else { -1.0 };
    let mut v = vec![
        Message::ValveCommand(ValveCommand {
            mode: ValveMode::Active,
            current_a: sign * 0.01 * f64::from(k),
            ttl_ms: 3,
            supervisor: NodeState::Running,
        }),
        Message::Sensor(SensorFrame {
            status: SensorStatus::default(),
            angle_rad: Some(sign * 0.001 * f64::from(k) + f64::from(node_id)),
            p1_pa: Some(1e6 * f64::from(node_id)),
            p2_pa: Some(2e6 + 1e3 * f64::from(k)),
        }),
    ];
    if k % 8 == 0 {
        for node in [Node::Controller, Node::Joint] {
            v.push(Message::Heartbeat(Heartbeat {
                node,
                state: NodeState::Running,
                fault: ehs_protocol::FaultCode(u16::from(node_id)),
                bad_crc_count: 0,
                lost_count: node_id,
                sequence_error_count: 0,
                error_passive: false,
            }));
        }
    }
    v
}

/// Two joints on one bus, 40 control cycles interleaved, and one e-stop of
/// the button: cantools names every frame after its joint (`ValveCommand`,
/// `ValveCommand_N2`, ...) and reads its values, the `candump | cantools
/// decode` of the docs shows the same names, and each joint's receivers
/// take exactly its own frames and the shared e-stop.
#[test]
fn cantools_decodes_the_traffic_of_two_joints() {
    let cfgs = [common::node_cfg(1), common::node_cfg(2)];
    let mut traffic: Vec<(u8, Message)> = Vec::new();
    for k in 0..40 {
        for node_id in [1u8, 2] {
            traffic.extend(cycle(node_id, k).into_iter().map(|m| (node_id, m)));
        }
        if k == 20 {
            let button = Message::EStop(ehs_protocol::EStop {
                source: ehs_protocol::EStopSource::ExternalButton,
                cause: ehs_protocol::EStopCause::ButtonPressed,
                engaged: true,
            });
            traffic.push((1, button));
        }
    }
    let mut receivers: Vec<(u8, Receiver)> = cfgs
        .iter()
        .zip([1u8, 2])
        .flat_map(|(cfg, n)| Stream::ALL.map(|s| (n, Receiver::new(s, cfg))))
        .collect();
    // One alive counter per stream on the bus, as every sender keeps them.
    let mut sent: HashMap<(u8, Stream), u32> = HashMap::new();
    let (mut frames, mut log, mut names) = (Vec::new(), String::new(), Vec::new());
    for (node_id, msg) in traffic {
        let stream = msg.stream();
        let sender = if stream.is_per_node() { node_id } else { 0 };
        let sent = sent.entry((sender, stream)).or_insert(0);
        let counter = (*sent % 16) as u8;
        let cfg = &cfgs[usize::from(node_id - 1)];
        let frame = encode(&msg, counter, cfg).unwrap_or_else(|e| panic!("{e}"));
        for (rx_node, rx) in &mut receivers {
            let class = rx.check(&frame).class;
            if rx.stream() == stream && (*rx_node == node_id || !stream.is_per_node()) {
                let first = if *sent == 0 {
                    Classification::Initial
                } else {
                    Classification::Ok
                };
                assert_eq!(class, first, "{msg:?} of node {node_id} at node {rx_node}");
            } else {
                assert_eq!(
                    class,
                    Classification::UnknownId,
                    "{msg:?} of node {node_id}"
                );
            }
        }
        frames.push(frame_json(&msg, counter, node_id, cfg));
        let data: String = frame.data.iter().map(|b| format!("{b:02X}")).collect();
        log.push_str(&format!(
            "(1700000000.{:06}) vcan0 {:03X}#{data}\n",
            frames.len(),
            frame.id.as_raw()
        ));
        names.push(message_name(stream, node_id));
        *sent += 1;
    }
    assert_eq!(frames.len(), 2 * (40 * 2 + 5 * 2) + 1);
    check_with_cantools("ehs_protocol_cantools_two_joints.json", &frames);

    let path = scratch("ehs_protocol_two_joints.log");
    std::fs::write(&path, &log).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoded = python(
        &["-m", "cantools", "decode", "--single-line", DBC_PATH],
        Some(&path),
    );
    let text = String::from_utf8_lossy(&decoded.stdout);
    assert!(
        decoded.status.success(),
        "cantools decode failed: {}\n{INSTALL}",
        String::from_utf8_lossy(&decoded.stderr)
    );
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), names.len(), "{text}");
    for (line, name) in lines.iter().zip(&names) {
        assert!(line.contains(&format!(" :: {name}(")), "{line}: not {name}");
    }
    assert!(names.iter().any(|n| n == "Sensor_N2") && names.iter().any(|n| n == "Sensor"));
}
