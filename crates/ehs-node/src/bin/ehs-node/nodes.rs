//! The nodes a run serves (`--node-id`, repeatable; node id 1 by default): for each its
//! protocol (the config's for its node id), its configuration (its `[[joint]]`'s view,
//! else the top level), its simulated joint and its node, with the fault injection of
//! `--fault-node` (default: every node).

use std::time::Duration;

use anyhow::{Context as _, bail};
use ehs_config::Config;
use ehs_node::node::{JointNode, NodeOptions};
use ehs_node::sim::SimJoint;
use ehs_protocol::{NODE_IDS, ProtocolConfig};

use crate::args::{Args, BusKind};

/// One node to serve.
pub(crate) struct NodeSpec {
    /// Its node id, 1..=4.
    pub(crate) node_id: u8,
    /// The configuration as its joint sees it (`Config::joint_view` of the `[[joint]]`
    /// with this node id, else the configuration itself).
    pub(crate) config: Config,
    /// Its protocol: the configuration's (with `--deadman-ms`) for its node id.
    pub(crate) proto: ProtocolConfig,
    /// Its simulated joint (plant, initial angle, faults, step).
    pub(crate) joint: SimJoint,
    /// The node, built (so every node setting is checked, whichever mode runs it).
    pub(crate) node: JointNode,
}

/// The node ids to serve, checked: each in 1..=4, none twice, only on SocketCAN; and
/// `--fault-node` one of them.
pub(crate) fn node_ids(args: &Args) -> anyhow::Result<Vec<u8>> {
    if args.bus == BusKind::Memory && !args.node_ids.is_empty() {
        bail!("--node-id is for --iface: --bus memory runs one joint (node id 1)");
    }
    for (i, &id) in args.node_ids.iter().enumerate() {
        if !NODE_IDS.contains(&id) {
            bail!(
                "--node-id {id}: a node id is {}..={}",
                NODE_IDS.start(),
                NODE_IDS.end()
            );
        }
        if args.node_ids[..i].contains(&id) {
            bail!("--node-id {id} is given twice (each node id is served once)");
        }
    }
    let ids = match args.node_ids.is_empty() {
        true => vec![1],
        false => args.node_ids.clone(),
    };
    if let Some(n) = args.faults.fault_node
        && !ids.contains(&n)
    {
        let served: Vec<String> = ids.iter().map(u8::to_string).collect();
        bail!(
            "--fault-node {n} is not a node id served (--node-id: {})",
            served.join(", ")
        );
    }
    Ok(ids)
}

/// The protocol of the loaded configuration with `--deadman-ms`, checked.
pub(crate) fn protocol(args: &Args, config: &Config) -> anyhow::Result<ProtocolConfig> {
    let mut proto = config.protocol();
    if let Some(ms) = args.deadman_ms {
        proto.timing.valve_deadman_us = ms.saturating_mul(1000);
    }
    proto.validate().map_err(|e| {
        let flag = if args.deadman_ms.is_some() {
            " (--deadman-ms)"
        } else {
            ""
        };
        anyhow::anyhow!("{e}{flag}")
    })?;
    Ok(proto)
}

/// The node of `node_id`: `proto` (the loaded one) for its node id, its joint's view of
/// `config`, the faults if `--fault-node` is unset or this node id.
pub(crate) fn spec(
    args: &Args,
    config: &Config,
    proto: &ProtocolConfig,
    node_id: u8,
) -> anyhow::Result<NodeSpec> {
    let proto = proto
        .for_node(node_id)
        .with_context(|| format!("--node-id {node_id}"))?;
    let config = match config.joints().iter().find(|j| j.node_id == node_id) {
        Some(joint) => config.joint_view(joint),
        None => config.clone(),
    };
    let initial_angle_rad = match args.initial_angle_deg {
        Some(deg) => deg.to_radians(),
        None => {
            let reference = config
                .reference
                .trajectory
                .build_within(&config.reference, &config.path_limits())?;
            reference.sample(0.0).pos_rad
        }
    };
    let faulty = args.faults.fault_node.is_none_or(|n| n == node_id);
    let mut joint = SimJoint {
        initial_angle_rad,
        step: Duration::from_micros(args.step_us),
        ..SimJoint::new(&config.plant)
    };
    if faulty {
        joint.valve_faults = args.faults.valve();
        joint.faults = args.faults.config();
    }
    let options = NodeOptions {
        faults: joint.faults,
        valve_faults: joint.valve_faults,
        step: joint.step,
        ..NodeOptions::new(&proto, initial_angle_rad)
    };
    let node = JointNode::new(&config.plant, &proto, &options)?;
    Ok(NodeSpec {
        node_id,
        config,
        proto,
        joint,
        node,
    })
}
