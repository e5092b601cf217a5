//! Shared fixtures: the test config, message generators, a frame of any
//! kind and length, and the expected DBC signal values of a message.

use ehs_protocol::embedded_can::{Frame, Id, StandardId};
use ehs_protocol::{
    EStop, EStopCause, EStopSource, Emergency, FaultCode, Heartbeat, Message, Node, NodeState,
    ProtocolConfig, SensorFrame, SensorStatus, Stream, ValveCommand, ValveMode,
};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::TestRunner;

/// Rated current of the test config, A (not a power of two on purpose).
pub const RATED_A: f64 = 1.3;

pub fn cfg() -> ProtocolConfig {
    ProtocolConfig::new(RATED_A)
}

/// The test config of joint `node_id` (1..=4).
pub fn node_cfg(node_id: u8) -> ProtocolConfig {
    cfg()
        .for_node(node_id)
        .unwrap_or_else(|e| panic!("node {node_id}: {e}"))
}

/// The DBC message name of `stream` on joint `node_id`: the stream's name
/// on node id 1 and for a shared stream, with the suffix `_N2`..`_N4` on
/// the other joints.
pub fn message_name(stream: Stream, node_id: u8) -> String {
    if node_id == 1 || !stream.is_per_node() {
        stream.name().to_owned()
    } else {
        format!("{}_N{node_id}", stream.name())
    }
}

/// `raw` as a standard ID; panics above 0x7FF.
pub fn standard_id(raw: u16) -> StandardId {
    StandardId::new(raw).unwrap_or_else(|| panic!("0x{raw:X} is not a standard ID"))
}

/// A received frame of any kind and length, including lengths a classic
/// CAN frame cannot have, as a misbehaving driver might hand it over.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AnyFrame {
    id: Id,
    remote: bool,
    data: Vec<u8>,
}

impl AnyFrame {
    /// A data frame with `data`, of any length.
    pub fn data(id: impl Into<Id>, data: &[u8]) -> Self {
        Self {
            id: id.into(),
            remote: false,
            data: data.to_vec(),
        }
    }

    /// A remote frame (no data).
    pub fn remote(id: impl Into<Id>) -> Self {
        Self {
            id: id.into(),
            remote: true,
            data: Vec::new(),
        }
    }
}

impl Frame for AnyFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        Some(Self::data(id, data))
    }

    fn new_remote(id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        Some(Self::remote(id))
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
        self.data.len()
    }

    fn data(&self) -> &[u8] {
        &self.data
    }
}

fn pick<T: Copy + core::fmt::Debug + 'static>(all: &'static [T]) -> impl Strategy<Value = T> {
    proptest::sample::select(all)
}

pub fn valve_command() -> impl Strategy<Value = Message> {
    const RUNNING: &[NodeState] = &[NodeState::Running, NodeState::Holding, NodeState::Stopping];
    let active = (-RATED_A..=RATED_A, 1..=255u8, pick(RUNNING))
        .prop_map(|(i, ttl, sup)| (ValveMode::Active, i, ttl, sup));
    let passive = (pick(ValveMode::ALL), 1..=255u8, pick(NodeState::ALL))
        .prop_filter("not active", |(m, ..)| *m != ValveMode::Active)
        .prop_map(|(m, ttl, sup)| (m, 0.0, ttl, sup));
    prop_oneof![active, passive].prop_map(|(mode, current_a, ttl_ms, supervisor)| {
        Message::ValveCommand(ValveCommand {
            mode,
            current_a,
            ttl_ms,
            supervisor,
        })
    })
}

pub fn sensor() -> impl Strategy<Value = Message> {
    let pressure = || proptest::option::of(0.0..=65_534_000.0f64);
    (
        any::<[bool; 4]>(),
        proptest::option::of(-3.2767..=3.2767f64),
        pressure(),
        pressure(),
    )
        .prop_map(|(bits, angle_rad, p1_pa, p2_pa)| {
            Message::Sensor(SensorFrame {
                status: SensorStatus {
                    deadman_latched: bits[0],
                    angle_fault: bits[1],
                    pressure_fault: bits[2],
                    valve_fault: bits[3],
                },
                angle_rad,
                p1_pa,
                p2_pa,
            })
        })
}

pub fn estop() -> impl Strategy<Value = Message> {
    (pick(EStopSource::ALL), pick(EStopCause::ALL), any::<bool>()).prop_map(
        |(source, cause, engaged)| {
            Message::EStop(EStop {
                source,
                cause,
                engaged,
            })
        },
    )
}

fn node() -> impl Strategy<Value = Node> {
    pick(&[Node::Controller, Node::Joint])
}

pub fn heartbeat() -> impl Strategy<Value = Message> {
    (
        node(),
        pick(NodeState::ALL),
        any::<u16>(),
        any::<[u8; 3]>(),
        any::<bool>(),
    )
        .prop_map(|(node, state, fault, counts, error_passive)| {
            Message::Heartbeat(Heartbeat {
                node,
                state,
                fault: FaultCode(fault),
                bad_crc_count: counts[0],
                lost_count: counts[1],
                sequence_error_count: counts[2],
                error_passive,
            })
        })
}

pub fn emergency() -> impl Strategy<Value = Message> {
    (node(), any::<u16>(), any::<[u8; 4]>()).prop_map(|(node, fault, data)| {
        Message::Emergency(Emergency {
            node,
            fault: FaultCode(fault),
            data,
        })
    })
}

pub fn any_message() -> impl Strategy<Value = Message> {
    prop_oneof![valve_command(), sensor(), estop(), heartbeat(), emergency()]
}

/// `n` messages drawn from `strategy` with a fixed seed.
pub fn draw(strategy: impl Strategy<Value = Message>, n: usize) -> Vec<Message> {
    let mut runner = TestRunner::deterministic();
    (0..n)
        .map(|_| match strategy.new_tree(&mut runner) {
            Ok(tree) => tree.current(),
            Err(e) => panic!("strategy failed: {e}"),
        })
        .collect()
}

/// Hand-picked edge cases: every stream, limits and special values.
pub fn edge_cases() -> Vec<Message> {
    let cmd = |mode, current_a, ttl_ms, supervisor| {
        Message::ValveCommand(ValveCommand {
            mode,
            current_a,
            ttl_ms,
            supervisor,
        })
    };
    let sensor = |angle_rad, p1_pa, p2_pa, nibble: u8| {
        Message::Sensor(SensorFrame {
            status: SensorStatus {
                deadman_latched: nibble & 1 != 0,
                angle_fault: nibble & 2 != 0,
                pressure_fault: nibble & 4 != 0,
                valve_fault: nibble & 8 != 0,
            },
            angle_rad,
            p1_pa,
            p2_pa,
        })
    };
    let mut v = vec![
        cmd(ValveMode::Active, RATED_A, 1, NodeState::Running),
        cmd(ValveMode::Active, -RATED_A, 255, NodeState::Stopping),
        cmd(ValveMode::Active, 0.0, 3, NodeState::Holding),
        cmd(ValveMode::Disabled, 0.0, 3, NodeState::Boot),
        cmd(ValveMode::Hold, 0.0, 3, NodeState::Holding),
        cmd(ValveMode::FaultReset, 0.0, 3, NodeState::Disarmed),
        sensor(None, None, None, 0xF),
        sensor(Some(3.2767), Some(0.0), Some(65_534_000.0), 0),
        sensor(Some(-3.2767), Some(21e6), Some(1e5), 0x5),
    ];
    for &source in EStopSource::ALL {
        v.push(Message::EStop(EStop {
            source,
            cause: EStopCause::ButtonPressed,
            engaged: true,
        }));
    }
    for node in [Node::Controller, Node::Joint] {
        v.push(Message::Heartbeat(Heartbeat {
            node,
            state: NodeState::EStop,
            fault: FaultCode::JOINT_COMMAND_TIMEOUT,
            bad_crc_count: 255,
            lost_count: 0,
            sequence_error_count: 17,
            error_passive: true,
        }));
        v.push(Message::Emergency(Emergency {
            node,
            fault: FaultCode::CTRL_SENSOR_TIMEOUT,
            data: [0xFF, 0x00, 0x80, 0x7F],
        }));
    }
    v
}

/// One message of every stream, in `Stream::ALL` order: the first edge case
/// of each.
pub fn one_per_stream() -> Vec<Message> {
    let cases = edge_cases();
    Stream::ALL
        .iter()
        .map(|&s| {
            *cases
                .iter()
                .find(|m| m.stream() == s)
                .unwrap_or_else(|| panic!("no edge case of {}", s.name()))
        })
        .collect()
}

/// One DBC signal value expected in an encoded frame.
pub struct Expected {
    pub signal: &'static str,
    /// Physical value as the DBC scales it (SetPoint in %, P1/P2 in kPa).
    pub value: f64,
    /// Value description (VAL_) the raw value must have, if any.
    pub choice: Option<String>,
}

fn plain(signal: &'static str, value: impl Into<f64>) -> Expected {
    Expected {
        signal,
        value: value.into(),
        choice: None,
    }
}

fn named(signal: &'static str, value: u8, name: impl core::fmt::Debug) -> Expected {
    Expected {
        signal,
        value: value.into(),
        choice: Some(format!("{name:?}")),
    }
}

fn fault(signal: &'static str, code: FaultCode) -> Expected {
    Expected {
        signal,
        value: code.0.into(),
        choice: code.name().map(str::to_owned),
    }
}

/// The value of every signal of `msg`'s DBC message, for a frame with
/// alive counter `counter` and CRC byte `crc`. `msg` must already be
/// quantised (a decoded message), so values are exact up to float rounding.
pub fn expected_signals(msg: &Message, counter: u8, crc: u8, rated_a: f64) -> Vec<Expected> {
    let mut v = vec![plain("Crc", crc), plain("Counter", counter)];
    match msg {
        Message::ValveCommand(c) => {
            let raw = (c.current_a / rated_a * 16384.0).round();
            v.push(named("Mode", c.mode.raw(), c.mode));
            v.push(plain("SetPoint", c.current_a / rated_a * 100.0));
            v.push(plain("SetPointInv", -raw - 1.0));
            v.push(plain("Ttl", c.ttl_ms));
            v.push(named("SupervisorState", c.supervisor.raw(), c.supervisor));
        }
        Message::Sensor(s) => {
            v.push(plain("DeadmanLatched", u8::from(s.status.deadman_latched)));
            v.push(plain("AngleFault", u8::from(s.status.angle_fault)));
            v.push(plain("PressureFault", u8::from(s.status.pressure_fault)));
            v.push(plain("ValveFault", u8::from(s.status.valve_fault)));
            v.push(match s.angle_rad {
                Some(a) => plain("Angle", a),
                None => Expected {
                    signal: "Angle",
                    value: -32768.0 * 1e-4,
                    choice: Some("Invalid".into()),
                },
            });
            for (signal, p) in [("P1", s.p1_pa), ("P2", s.p2_pa)] {
                v.push(match p {
                    Some(p) => plain(signal, p / 1000.0),
                    None => Expected {
                        signal,
                        value: 65535.0,
                        choice: Some("NotAvailable".into()),
                    },
                });
            }
        }
        Message::EStop(e) => {
            v.push(plain("Engaged", u8::from(e.engaged)));
            v.push(named("Source", e.source.raw(), e.source));
            v.push(named("Cause", e.cause.raw(), e.cause));
        }
        Message::Heartbeat(h) => {
            v.push(plain("ErrorPassive", u8::from(h.error_passive)));
            v.push(named("NodeState", h.state.raw(), h.state));
            v.push(fault("FaultCode", h.fault));
            v.push(plain("BadCrcCount", h.bad_crc_count));
            v.push(plain("LostCount", h.lost_count));
            v.push(plain("SequenceErrorCount", h.sequence_error_count));
        }
        Message::Emergency(e) => {
            v.push(fault("FaultCode", e.fault));
            v.push(plain("FaultData", u32::from_le_bytes(e.data)));
        }
    }
    v
}

/// Whether `a` and `b` agree to float rounding.
pub fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}
