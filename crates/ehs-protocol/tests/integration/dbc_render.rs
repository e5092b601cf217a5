//! `config/ehs.dbc` is rendered from the Rust definitions: the streams of
//! every node id with their IDs, senders, receivers, timing and data IDs
//! from `ProtocolConfig::for_node`, the value tables from the Rust enums,
//! the signal layouts from the table below (which `dbc.rs` and
//! `cantools.rs` check against the codec). The test fails when the file
//! differs; `EHS_WRITE_DBC=1 cargo test -p ehs-protocol --test integration
//! dbc_render` rewrites it.

use std::fmt::Write as _;

use ehs_protocol::{
    EStopCause, EStopSource, FaultCode, NODE_IDS, NodeState, ProtocolConfig, Stream, ValveMode,
};

use crate::common::message_name;
use crate::dbc::DBC_PATH;

/// The variable that makes the test rewrite `config/ehs.dbc`.
const WRITE_VAR: &str = "EHS_WRITE_DBC";

/// One signal of a DBC message (little-endian, offset 0).
struct Sig {
    name: &'static str,
    start: u8,
    size: u8,
    signed: bool,
    factor: f64,
    min: f64,
    max: f64,
    unit: &'static str,
}

const fn sig(name: &'static str, start: u8, size: u8, min: f64, max: f64) -> Sig {
    Sig {
        name,
        start,
        size,
        signed: false,
        factor: 1.0,
        min,
        max,
        unit: "",
    }
}

/// Smallest and largest raw value of a wire enum.
fn span<T: Copy>(all: &[T], raw: fn(T) -> u8) -> (f64, f64) {
    let raws = all.iter().map(|&v| f64::from(raw(v)));
    let min = raws.clone().fold(f64::INFINITY, f64::min);
    (min, raws.fold(f64::NEG_INFINITY, f64::max))
}

/// The signals of a stream's frames, bytes 0 and 1 first.
fn signals(stream: Stream) -> Vec<Sig> {
    let mut v = vec![
        sig("Crc", 0, 8, 0.0, 255.0),
        sig("Counter", 8, 4, 0.0, 15.0),
    ];
    let state = span(NodeState::ALL, NodeState::raw);
    match stream {
        Stream::ValveCommand => {
            let mode = span(ValveMode::ALL, ValveMode::raw);
            let set_point = Sig {
                signed: true,
                factor: 100.0 / 16384.0,
                unit: "%",
                ..sig("SetPoint", 16, 16, -100.0, 100.0)
            };
            let inverse = Sig {
                signed: true,
                ..sig("SetPointInv", 32, 16, -32768.0, 32767.0)
            };
            v.extend([sig("Mode", 12, 4, mode.0, mode.1), set_point, inverse]);
            v.push(Sig {
                unit: "ms",
                ..sig("Ttl", 48, 8, 1.0, 255.0)
            });
            v.push(sig("SupervisorState", 56, 8, state.0, state.1));
        }
        Stream::Sensor => {
            for (i, name) in [
                "DeadmanLatched",
                "AngleFault",
                "PressureFault",
                "ValveFault",
            ]
            .into_iter()
            .enumerate()
            {
                v.push(sig(name, 12 + i as u8, 1, 0.0, 1.0));
            }
            v.push(Sig {
                signed: true,
                factor: 1e-4,
                unit: "rad",
                ..sig("Angle", 16, 16, -3.2767, 3.2767)
            });
            for (name, start) in [("P1", 32), ("P2", 48)] {
                v.push(Sig {
                    unit: "kPa",
                    ..sig(name, start, 16, 0.0, 65534.0)
                });
            }
        }
        Stream::HeartbeatController | Stream::HeartbeatJoint => v.extend([
            sig("ErrorPassive", 12, 1, 0.0, 1.0),
            sig("NodeState", 16, 8, state.0, state.1),
            sig("FaultCode", 24, 16, 0.0, 65535.0),
            sig("BadCrcCount", 40, 8, 0.0, 255.0),
            sig("LostCount", 48, 8, 0.0, 255.0),
            sig("SequenceErrorCount", 56, 8, 0.0, 255.0),
        ]),
        Stream::EmergencyController | Stream::EmergencyJoint => v.extend([
            sig("FaultCode", 16, 16, 0.0, 65535.0),
            sig("FaultData", 32, 32, 0.0, 4_294_967_295.0),
        ]),
        _ => {
            let source = span(EStopSource::ALL, EStopSource::raw);
            let cause = span(EStopCause::ALL, EStopCause::raw);
            v.extend([
                sig("Engaged", 12, 1, 0.0, 1.0),
                sig("Source", 16, 8, source.0, source.1),
                sig("Cause", 24, 8, cause.0, cause.1),
            ]);
        }
    }
    v
}

/// The DBC node of the valve/joint node of `node_id`.
fn joint(node_id: u8) -> String {
    if node_id == 1 {
        "JOINT".to_owned()
    } else {
        format!("JOINT_N{node_id}")
    }
}

/// Sender and receivers of a stream of joint `node_id`.
fn nodes(stream: Stream, node_id: u8) -> (String, Vec<String>) {
    let (ehsd, ehsctl) = ("EHSD".to_owned(), "EHSCTL".to_owned());
    let every_joint = || NODE_IDS.map(joint);
    match stream {
        Stream::EStopButton => (
            "ESTOP_BUTTON".into(),
            [ehsd].into_iter().chain(every_joint()).collect(),
        ),
        Stream::EStopOperator => (ehsctl, [ehsd].into_iter().chain(every_joint()).collect()),
        Stream::EStopController | Stream::ValveCommand => (ehsd, vec![joint(node_id)]),
        Stream::EmergencyController | Stream::HeartbeatController => {
            (ehsd, vec![joint(node_id), ehsctl])
        }
        Stream::EStopJoint | Stream::Sensor => (joint(node_id), vec![ehsd]),
        Stream::EmergencyJoint | Stream::HeartbeatJoint => (joint(node_id), vec![ehsd, ehsctl]),
    }
}

const CRC_COMMENT: &str = "E2E Profile 2 CRC: CRC-8/AUTOSAR (poly 0x2F, init 0xFF, xorout 0xFF) \
                           over bytes 1..7 followed by E2EDataIDs[Counter].";
const COUNTER_COMMENT: &str = "E2E alive counter 0..15, +1 per frame, wraps 15 -> 0.";

/// The message comment and the signal comments of a stream.
fn comments(stream: Stream) -> (&'static str, Vec<(&'static str, &'static str)>) {
    let mut signals = vec![("Crc", CRC_COMMENT), ("Counter", COUNTER_COMMENT)];
    let message = match stream {
        Stream::ValveCommand => {
            signals.extend([
                ("Mode", "Must be Active for a non-zero SetPoint; Active needs SupervisorState Running, Holding or Stopping."),
                ("SetPointInv", "Bitwise inverse of the raw SetPoint; receivers reject a mismatch."),
                ("Ttl", "Time to live of this set point, ms, 1..255."),
                ("SupervisorState", "Controller supervisor state."),
            ]);
            "Valve command, 1 kHz. SetPoint in percent of the rated current (16384 = 100 %, valid \
             range +-100 %); SetPointInv must be its bitwise inverse; the valve node applies the \
             set point for at most Ttl ms and goes fail-safe by itself without a newer valid command."
        }
        Stream::Sensor => {
            signals.push((
                "DeadmanLatched",
                "Valve command deadman tripped; latched until Mode FaultReset.",
            ));
            "Joint angle and chamber pressures, 1 kHz. Angle raw -32768 = invalid; P1/P2 raw 65535 = not available."
        }
        Stream::HeartbeatController | Stream::HeartbeatJoint => {
            signals.extend([
                (
                    "ErrorPassive",
                    "1 = the node's CAN controller is error-passive.",
                ),
                ("FaultCode", "Latched fault, 0 = none."),
            ]);
            "Node heartbeat. BadCrcCount, LostCount and SequenceErrorCount are free-running modulo \
             256 over all protected streams the node receives; compare successive heartbeats."
        }
        Stream::EmergencyController | Stream::EmergencyJoint => {
            signals.push(("FaultData", "Fault-specific data, little-endian."));
            "Fault event, sent once per raised fault; FaultCode 0 announces that all faults were \
             cleared (never re-energises)."
        }
        _ => {
            signals.extend([
                ("Engaged", "1 while the source requests the stop, 0 = source released its request (re-arm still needs an explicit arm)."),
                ("Source", "Must match the transmitter of this ID."),
            ]);
            "Emergency stop: sent at once on the event, repeated, then every GenMsgCycleTime while \
             Engaged. Receivers latch it. Bytes 4..7 reserved, zero."
        }
    };
    (message, signals)
}

/// The value descriptions of a stream's signals, highest value first.
fn value_tables(stream: Stream) -> Vec<(&'static str, Vec<(i64, String)>)> {
    fn table<T: Copy + core::fmt::Debug>(all: &[T], raw: fn(T) -> u8) -> Vec<(i64, String)> {
        let mut v: Vec<_> = all
            .iter()
            .map(|&x| (i64::from(raw(x)), format!("{x:?}")))
            .collect();
        v.sort_by_key(|x| core::cmp::Reverse(x.0));
        v
    }
    let faults: Vec<(i64, String)> = (0..=u16::MAX)
        .rev()
        .filter_map(|c| Some((i64::from(c), FaultCode(c).name()?.to_owned())))
        .collect();
    let states = table(NodeState::ALL, NodeState::raw);
    match stream {
        Stream::ValveCommand => vec![
            ("Mode", table(ValveMode::ALL, ValveMode::raw)),
            ("SupervisorState", states),
        ],
        Stream::Sensor => vec![
            ("Angle", vec![(-32768, "Invalid".into())]),
            ("P1", vec![(65535, "NotAvailable".into())]),
            ("P2", vec![(65535, "NotAvailable".into())]),
        ],
        Stream::HeartbeatController | Stream::HeartbeatJoint => {
            vec![("FaultCode", faults), ("NodeState", states)]
        }
        Stream::EmergencyController | Stream::EmergencyJoint => vec![("FaultCode", faults)],
        _ => vec![
            ("Source", table(EStopSource::ALL, EStopSource::raw)),
            ("Cause", table(EStopCause::ALL, EStopCause::raw)),
        ],
    }
}

/// One message of the DBC: a stream of one joint, or a shared stream.
struct Msg {
    stream: Stream,
    node_id: u8,
    cfg: ProtocolConfig,
}

impl Msg {
    fn id(&self) -> u16 {
        self.cfg.id(self.stream)
    }
}

/// Every message: the streams of node id 1 and the per-node streams of the
/// others, in ID (priority) order.
fn messages(base: &ProtocolConfig) -> Vec<Msg> {
    let mut all = Vec::new();
    for node_id in NODE_IDS {
        let cfg = base
            .for_node(node_id)
            .unwrap_or_else(|e| panic!("node {node_id}: {e}"));
        for stream in Stream::ALL {
            if node_id == 1 || stream.is_per_node() {
                all.push(Msg {
                    stream,
                    node_id,
                    cfg,
                });
            }
        }
    }
    all.sort_by_key(Msg::id);
    all
}

fn render_header(out: &mut String) {
    out.push_str("VERSION \"ehs-protocol 1\"\n\n\nNS_ :\n");
    for ns in [
        "NS_DESC_",
        "CM_",
        "BA_DEF_",
        "BA_",
        "VAL_",
        "BA_DEF_DEF_",
        "BA_DEF_SGTYPE_",
        "SIG_VALTYPE_",
    ] {
        let _ = writeln!(out, "\t{ns}");
    }
    let joints: Vec<String> = NODE_IDS.map(joint).collect();
    let _ = writeln!(
        out,
        "\nBS_:\n\nBU_: EHSD {} ESTOP_BUTTON EHSCTL\n",
        joints.join(" ")
    );
}

fn render_messages(out: &mut String, messages: &[Msg]) {
    for m in messages {
        let (sender, receivers) = nodes(m.stream, m.node_id);
        let name = message_name(m.stream, m.node_id);
        let _ = writeln!(out, "BO_ {} {name}: 8 {sender}", m.id());
        for s in signals(m.stream) {
            let _ = writeln!(
                out,
                " SG_ {} : {}|{}@1{} ({},0) [{}|{}] \"{}\" {}",
                s.name,
                s.start,
                s.size,
                if s.signed { '-' } else { '+' },
                s.factor,
                s.min,
                s.max,
                s.unit,
                receivers.join(",")
            );
        }
        out.push('\n');
    }
}

fn render_comments(out: &mut String, messages: &[Msg]) {
    out.push_str(
        "\nCM_ \"ehsd CAN protocol: classic CAN, 1 Mbit/s, standard IDs, little-endian signals, \
         every frame 8 bytes and protected AUTOSAR E2E Profile 2 style. Up to four joints \
         (node ids 1..4) share a bus: the messages of node id n > 1 are named with the suffix \
         _Nn, their IDs are node id 1's + 0x10 x (n - 1) and their E2E data IDs node id 1's \
         XOR (n - 1); EStopButton and EStopOperator are shared by all joints. Specification: \
         docs/protocol.md.\";\n",
    );
    out.push_str("CM_ BU_ EHSD \"Controller daemon ehsd: drives the joints of every node id.\";\n");
    for node_id in NODE_IDS {
        let _ = writeln!(
            out,
            "CM_ BU_ {} \"Valve/joint node of node id {node_id}: valve driver with its own \
             command deadman, angle and pressure sensors.\";",
            joint(node_id)
        );
    }
    out.push_str("CM_ BU_ ESTOP_BUTTON \"External emergency stop button node.\";\n");
    out.push_str("CM_ BU_ EHSCTL \"Operator tool ehsctl.\";\n");
    for m in messages {
        let (message, signals) = comments(m.stream);
        let id = m.id();
        if m.node_id == 1 {
            let _ = writeln!(out, "CM_ BO_ {id} \"{message}\";");
        } else {
            let _ = writeln!(out, "CM_ BO_ {id} \"Node id {}: {message}\";", m.node_id);
        }
        for (signal, comment) in signals {
            let _ = writeln!(out, "CM_ SG_ {id} {signal} \"{comment}\";");
        }
    }
}

fn render_attributes(out: &mut String, messages: &[Msg]) {
    out.push_str(
        "\nBA_DEF_ \"BusType\" STRING ;\n\
         BA_DEF_ \"Baudrate\" INT 0 1000000;\n\
         BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n\
         BA_DEF_ BO_ \"GenMsgSendType\" ENUM  \"Cyclic\",\"Event\",\"CyclicIfActive\";\n\
         BA_DEF_ BO_ \"RxTimeoutMs\" INT 0 65535;\n\
         BA_DEF_ BO_ \"E2EProfile\" STRING ;\n\
         BA_DEF_ BO_ \"E2EDataIDs\" STRING ;\n\
         BA_DEF_DEF_ \"BusType\" \"CAN\";\n\
         BA_DEF_DEF_ \"Baudrate\" 1000000;\n\
         BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\n\
         BA_DEF_DEF_ \"GenMsgSendType\" \"Cyclic\";\n\
         BA_DEF_DEF_ \"RxTimeoutMs\" 0;\n\
         BA_DEF_DEF_ \"E2EProfile\" \"AUTOSAR_P02\";\n\
         BA_DEF_DEF_ \"E2EDataIDs\" \"\";\n\
         BA_ \"BusType\" \"CAN\";\n\
         BA_ \"Baudrate\" 1000000;\n",
    );
    for m in messages {
        let (cfg, id) = (&m.cfg, m.id());
        let ms = |d: core::time::Duration| d.as_millis();
        // GenMsgSendType: 0 Cyclic, 1 Event, 2 CyclicIfActive.
        let (cycle_ms, send_type) = match cfg.period(m.stream) {
            Some(period) => (ms(period), 0),
            None if m.stream.is_estop() => (u128::from(cfg.timing.estop_period_us / 1000), 2),
            None => (0, 1),
        };
        let _ = writeln!(out, "BA_ \"GenMsgCycleTime\" BO_ {id} {cycle_ms};");
        let _ = writeln!(out, "BA_ \"GenMsgSendType\" BO_ {id} {send_type};");
        if let Some(timeout) = cfg.timeout(m.stream) {
            let _ = writeln!(out, "BA_ \"RxTimeoutMs\" BO_ {id} {};", ms(timeout));
        }
        let data_ids: Vec<String> = cfg
            .data_ids(m.stream)
            .iter()
            .map(|d| format!("0x{d:02X}"))
            .collect();
        let _ = writeln!(
            out,
            "BA_ \"E2EDataIDs\" BO_ {id} \"{}\";",
            data_ids.join(",")
        );
    }
}

fn render_value_tables(out: &mut String, messages: &[Msg]) {
    out.push('\n');
    for m in messages {
        for (signal, table) in value_tables(m.stream) {
            let _ = write!(out, "VAL_ {} {signal}", m.id());
            for (value, name) in table {
                let _ = write!(out, " {value} \"{name}\"");
            }
            out.push_str(" ;\n");
        }
    }
}

/// The DBC text of the default configuration.
fn render() -> String {
    let base = ProtocolConfig::new(1.0);
    let messages = messages(&base);
    let mut out = String::new();
    render_header(&mut out);
    render_messages(&mut out, &messages);
    render_comments(&mut out, &messages);
    render_attributes(&mut out, &messages);
    render_value_tables(&mut out, &messages);
    out
}

#[test]
fn dbc_file_is_rendered_from_the_rust_definitions() {
    let rendered = render();
    if std::env::var_os(WRITE_VAR).is_some() {
        std::fs::write(DBC_PATH, &rendered).unwrap_or_else(|e| panic!("{DBC_PATH}: {e}"));
    }
    let file = std::fs::read_to_string(DBC_PATH).unwrap_or_else(|e| panic!("{DBC_PATH}: {e}"));
    if let Some((n, (want, got))) = rendered
        .lines()
        .zip(file.lines())
        .enumerate()
        .find(|(_, (a, b))| a != b)
    {
        panic!(
            "{DBC_PATH} line {}:\n  file:     {got}\n  rendered: {want}\n\
             rewrite it with {WRITE_VAR}=1 cargo test -p ehs-protocol --test integration dbc_render",
            n + 1
        );
    }
    assert_eq!(
        rendered.lines().count(),
        file.lines().count(),
        "{DBC_PATH}: rewrite it with {WRITE_VAR}=1"
    );
    assert_eq!(rendered, file, "{DBC_PATH}: line endings differ");
}
