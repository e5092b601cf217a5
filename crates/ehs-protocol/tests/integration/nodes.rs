//! Several joints on one bus (node ids 1..=4): each joint's CAN IDs and data
//! IDs, the checks over a set of joints, and that no frame of one joint's
//! stream passes as another's.

use ehs_protocol::{
    DecodeError, NODE_IDS, ProtocolConfig, RawFrame, Receiver, Stream, decode, encode,
};

use crate::common::{self, node_cfg, standard_id};

/// The CAN IDs of every stream, in `Stream::ALL` order, per node id.
const IDS: [[u16; 10]; 4] = [
    [
        0x010, 0x011, 0x012, 0x013, 0x081, 0x082, 0x100, 0x101, 0x701, 0x702,
    ],
    [
        0x010, 0x011, 0x022, 0x023, 0x091, 0x092, 0x110, 0x111, 0x711, 0x712,
    ],
    [
        0x010, 0x011, 0x032, 0x033, 0x0A1, 0x0A2, 0x120, 0x121, 0x721, 0x722,
    ],
    [
        0x010, 0x011, 0x042, 0x043, 0x0B1, 0x0B2, 0x130, 0x131, 0x731, 0x732,
    ],
];

/// The data ID of every stream (the same at every counter), per node id.
const DATA_IDS: [[u8; 10]; 4] = [
    [0x10, 0x20, 0x30, 0x40, 0x50, 0x60, 0x70, 0x80, 0x90, 0xA0],
    [0x10, 0x20, 0x31, 0x41, 0x51, 0x61, 0x71, 0x81, 0x91, 0xA1],
    [0x10, 0x20, 0x32, 0x42, 0x52, 0x62, 0x72, 0x82, 0x92, 0xA2],
    [0x10, 0x20, 0x33, 0x43, 0x53, 0x63, 0x73, 0x83, 0x93, 0xA3],
];

fn rejected(result: Result<impl core::fmt::Debug, ehs_protocol::Invalid>) -> ehs_protocol::Invalid {
    match result {
        Err(e) => e,
        Ok(v) => panic!("accepted: {v:?}"),
    }
}

#[test]
fn node_1_is_exactly_the_single_joint_protocol() {
    let cfg = common::cfg();
    let node_1 = node_cfg(1);
    assert_eq!(node_1, cfg);
    assert_eq!(node_1.node_id(), 1);
    for (i, stream) in Stream::ALL.into_iter().enumerate() {
        assert_eq!(node_1.id(stream), IDS[0][i], "{}", stream.name());
        assert_eq!(
            node_1.data_ids(stream),
            &[DATA_IDS[0][i]; 16],
            "{}",
            stream.name()
        );
    }
}

#[test]
fn every_node_has_its_ids_and_data_ids_and_shares_two_estops() {
    let shared: Vec<_> = Stream::ALL
        .into_iter()
        .filter(|s| !s.is_per_node())
        .collect();
    assert_eq!(shared, [Stream::EStopButton, Stream::EStopOperator]);
    let base = common::cfg();
    for node_id in NODE_IDS {
        let cfg = node_cfg(node_id);
        let n = usize::from(node_id - 1);
        assert_eq!(cfg.node_id(), node_id);
        for (i, stream) in Stream::ALL.into_iter().enumerate() {
            assert_eq!(
                cfg.id(stream),
                IDS[n][i],
                "node {node_id} {}",
                stream.name()
            );
            assert_eq!(
                cfg.data_ids(stream),
                &[DATA_IDS[n][i]; 16],
                "node {node_id} {}",
                stream.name()
            );
            assert_eq!(cfg.stream_of(u32::from(IDS[n][i])), Some(stream));
        }
        // Everything but the IDs and data IDs is the loaded configuration's.
        assert_eq!(cfg.timing, base.timing);
        assert_eq!(cfg.rated_current_a, base.rated_current_a);
        assert_eq!(cfg.max_delta_counter, base.max_delta_counter);
        assert_eq!(cfg.validate(), Ok(()), "node {node_id}");
    }
}

#[test]
fn a_configured_base_moves_every_node_and_a_list_varies_per_node() {
    let mut base = common::cfg();
    base.ids.sensor = 0x105;
    base.data_ids.valve_command = core::array::from_fn(|c| 0xB0 + c as u8);
    assert_eq!(base.validate_nodes(&[1, 2, 3, 4]), Ok(()));
    let node_3 = base.for_node(3).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(node_3.id(Stream::Sensor), 0x125);
    assert_eq!(node_3.id(Stream::ValveCommand), 0x120);
    let list: [u8; 16] = core::array::from_fn(|c| (0xB0 + c as u8) ^ 2);
    assert_eq!(node_3.data_ids(Stream::ValveCommand), &list);
}

#[test]
fn for_node_rejects_bad_node_ids_derived_configs_and_ids_beyond_11_bits() {
    let cfg = common::cfg();
    for bad in [0, 5, 255] {
        let e = rejected(cfg.for_node(bad));
        assert_eq!(e.key, "joint.node_id");
        assert!(
            e.reason
                .contains(&format!("node id {bad} is outside 1..=4")),
            "{e}"
        );
    }
    let e = rejected(node_cfg(2).for_node(3));
    assert_eq!(e.key, "joint.node_id");
    assert!(e.reason.contains("node id 2's configuration"), "{e}");
    let e = rejected(node_cfg(2).validate_nodes(&[2]));
    assert_eq!(e.key, "joint.node_id");

    let mut high = common::cfg();
    high.ids.heartbeat_joint = 0x7F0;
    assert_eq!(high.validate(), Ok(()));
    assert!(high.for_node(1).is_ok());
    let e = rejected(high.for_node(2));
    assert_eq!(e.key, "bus.ids.heartbeat_joint");
    assert!(
        e.reason.contains("0x800 of node id 2 (0x7F0 + 0x10 x 1)"),
        "{e}"
    );
    let e = rejected(high.validate_nodes(&[1, 2]));
    assert_eq!(e.key, "bus.ids.heartbeat_joint");
    assert!(
        e.reason.contains("0x800 of node id 2 is not a standard"),
        "{e}"
    );
    // The largest ID a TOML u16 can hold does not overflow.
    high.ids.heartbeat_joint = u16::MAX;
    assert_eq!(rejected(high.for_node(4)).key, "bus.ids.heartbeat_joint");
    assert_eq!(
        rejected(high.validate_nodes(&[4])).key,
        "bus.ids.heartbeat_joint"
    );
}

#[test]
fn the_defaults_fit_every_set_of_joints() {
    let cfg = common::cfg();
    for set in 1..16u8 {
        let nodes: Vec<u8> = NODE_IDS.filter(|n| set >> (n - 1) & 1 == 1).collect();
        assert_eq!(cfg.validate_nodes(&nodes), Ok(()), "{nodes:?}");
        let reversed: Vec<u8> = nodes.iter().rev().copied().collect();
        assert_eq!(cfg.validate_nodes(&reversed), Ok(()), "{reversed:?}");
    }
}

#[test]
fn a_bus_needs_distinct_node_ids_in_range() {
    let cfg = common::cfg();
    let cases: [(&[u8], &str); 4] = [
        (&[], "no node id"),
        (&[1, 0], "node id 0 is outside 1..=4"),
        (&[2, 5], "node id 5 is outside 1..=4"),
        (&[1, 3, 1], "node id 1 is given twice on one bus"),
    ];
    for (nodes, reason) in cases {
        let e = rejected(cfg.validate_nodes(nodes));
        assert_eq!(e.key, "joint.node_id", "{nodes:?}");
        assert!(e.reason.contains(reason), "{nodes:?}: {e}");
    }
}

#[test]
fn validate_nodes_keeps_the_single_joint_rules() {
    let mut cfg = common::cfg();
    cfg.rated_current_a = f64::NAN;
    assert_eq!(
        rejected(cfg.validate_nodes(&[1, 2])).key,
        "bus.rated_current_a"
    );
    let mut cfg = common::cfg();
    cfg.timing.sensor_timeout_us = 500;
    assert_eq!(
        rejected(cfg.validate_nodes(&[3])).key,
        "bus.timing.sensor_timeout_us"
    );
    let mut cfg = common::cfg();
    cfg.ids.sensor = cfg.ids.valve_command;
    let e = rejected(cfg.validate_nodes(&[4]));
    assert_eq!(e.key, "bus.ids.sensor");
    assert!(
        e.reason
            .contains("0x130 of node id 4 is already used by bus.ids.valve_command of node id 4"),
        "{e}"
    );
}

#[test]
fn a_base_that_collides_across_nodes_is_rejected_naming_both() {
    let mut cfg = common::cfg();
    cfg.ids.sensor = 0x110; // node 2's valve command
    assert_eq!(cfg.validate(), Ok(()), "fine for one joint");
    assert_eq!(cfg.validate_nodes(&[1]), Ok(()));
    assert_eq!(cfg.validate_nodes(&[2]), Ok(()));
    assert_eq!(cfg.validate_nodes(&[1, 3]), Ok(()));
    let e = rejected(cfg.validate_nodes(&[1, 2]));
    assert_eq!(e.key, "bus.ids.valve_command");
    assert!(
        e.reason
            .contains("0x110 of node id 2 is already used by bus.ids.sensor of node id 1"),
        "{e}"
    );
    assert!(e.reason.contains("+ 0x10 x (n - 1)"), "{e}");
    // The other order blames the other node.
    let e = rejected(cfg.validate_nodes(&[2, 1]));
    assert_eq!(e.key, "bus.ids.sensor");
    assert!(e.reason.contains("of node id 1 is already used by"), "{e}");

    // A shared stream is on every joint's bus.
    let mut cfg = common::cfg();
    cfg.ids.estop_button = 0x032; // node 3's controller e-stop
    assert_eq!(cfg.validate_nodes(&[1, 2]), Ok(()));
    let e = rejected(cfg.validate_nodes(&[3]));
    assert_eq!(e.key, "bus.ids.estop_controller");
    assert!(
        e.reason
            .contains("used by bus.ids.estop_button (shared by all joints)"),
        "{e}"
    );
}

#[test]
fn priorities_hold_across_nodes() {
    // Node 1's joint e-stop is below every other frame, node 2's is not.
    let mut cfg = common::cfg();
    cfg.ids.estop_joint = 0x073;
    assert_eq!(cfg.validate_nodes(&[1]), Ok(()));
    let e = rejected(cfg.validate_nodes(&[1, 2]));
    assert_eq!(e.key, "bus.ids.estop_joint");
    assert!(
        e.reason.contains(
            "0x083 of node id 2 must be lower (higher priority) than \
             bus.ids.emergency_controller of node id 1 = 0x081"
        ),
        "{e}"
    );
    // Node 4's valve command is above node 1's heartbeats.
    let mut cfg = common::cfg();
    cfg.ids.heartbeat_controller = 0x125;
    cfg.ids.heartbeat_joint = 0x126;
    assert_eq!(cfg.validate_nodes(&[1, 2, 3]), Ok(()));
    let e = rejected(cfg.validate_nodes(&[1, 2, 3, 4]));
    assert_eq!(e.key, "bus.ids.valve_command");
    assert!(
        e.reason.contains(
            "0x130 of node id 4 must be lower (higher priority) than \
             bus.ids.heartbeat_controller of node id 1 = 0x125"
        ),
        "{e}"
    );
}

#[test]
fn data_ids_must_differ_across_nodes() {
    let mut cfg = common::cfg();
    cfg.data_ids.sensor = [0x71; 16]; // node 2's valve command
    for ok in [[1, 3], [1, 4], [2, 3], [2, 4]] {
        assert_eq!(cfg.validate_nodes(&ok), Ok(()), "{ok:?}");
    }
    let e = rejected(cfg.validate_nodes(&[1, 2]));
    assert_eq!(e.key, "bus.data_ids.valve_command");
    assert!(
        e.reason.contains(
            "data ID 0x71 at counter 0 of node id 2 equals that of bus.data_ids.sensor of node id 1"
        ),
        "{e}"
    );
    assert!(e.reason.contains("XOR (n - 1)"), "{e}");

    let mut cfg = common::cfg();
    cfg.data_ids.estop_operator = [0x43; 16]; // node 4's joint e-stop
    assert_eq!(cfg.validate_nodes(&[1, 2, 3]), Ok(()));
    let e = rejected(cfg.validate_nodes(&[4]));
    assert_eq!(e.key, "bus.data_ids.estop_joint");
    assert!(
        e.reason
            .contains("bus.data_ids.estop_operator (shared by all joints)"),
        "{e}"
    );
}

/// Whether streams `a` on node `i` and `b` on node `j` are one and the same
/// stream on the bus: the same per-node stream of one joint, or the same
/// shared stream.
fn same_stream(a: Stream, i: u8, b: Stream, j: u8) -> bool {
    a == b && (i == j || !a.is_per_node())
}

/// Every frame of every stream of every joint, at every counter, fails
/// everywhere else: put on the ID of any other (stream, node) it fails the
/// CRC (decode and receiver), and with its own ID it is no other joint's.
#[test]
fn no_frame_of_one_stream_and_joint_passes_as_another() {
    let messages = common::one_per_stream();
    let cfgs: Vec<ProtocolConfig> = NODE_IDS.map(node_cfg).collect();
    let mut checked = 0;
    for (i, cfg_i) in NODE_IDS.zip(&cfgs) {
        for (msg, a) in messages.iter().zip(Stream::ALL) {
            for counter in 0..16 {
                let frame = encode(msg, counter, cfg_i).unwrap_or_else(|e| panic!("{e}"));
                for (j, cfg_j) in NODE_IDS.zip(&cfgs) {
                    for b in Stream::ALL {
                        let what = format!(
                            "{} of node {i} as {} of node {j}, counter {counter}",
                            a.name(),
                            b.name()
                        );
                        let moved = RawFrame {
                            id: standard_id(cfg_j.id(b)),
                            data: frame.data,
                        };
                        let mut rx = Receiver::new(b, cfg_j);
                        let own_id = Receiver::new(b, cfg_j).check(&frame).class;
                        if same_stream(a, i, b, j) {
                            assert_eq!(decode(&moved, cfg_j), Ok((*msg, counter)), "{what}");
                            assert!(rx.check(&moved).class.is_usable(), "{what}");
                            assert!(own_id.is_usable(), "{what}");
                        } else {
                            assert!(
                                matches!(decode(&moved, cfg_j), Err(DecodeError::BadCrc { .. })),
                                "{what}"
                            );
                            let class = rx.check(&moved).class;
                            assert_eq!(class, ehs_protocol::Classification::BadCrc, "{what}");
                            assert_eq!(own_id, ehs_protocol::Classification::UnknownId, "{what}");
                        }
                        checked += 1;
                    }
                }
            }
        }
    }
    assert_eq!(checked, 40 * 40 * 16);
}
