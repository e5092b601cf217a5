//! The joints on one bus: the CAN IDs and E2E data IDs of node ids 1..=4,
//! derived from the `[bus]` section (`docs/protocol.md`, "Joints").
//!
//! Node id 1 uses `[bus.ids]` and `[bus.data_ids]` as they are. Node id n
//! sends and receives every [per-node](Stream::is_per_node) stream at
//! the configured ID + [`NODE_ID_STRIDE`] × (n − 1), with the configured
//! data ID list XOR (n − 1); the shared streams (the button's and the
//! operator's e-stops) are the same for every node id.

use core::ops::RangeInclusive;

use super::rules::{Endpoint, id_key};
use super::{DataIdList, Invalid, MAX_STANDARD_ID, ProtocolConfig};
use crate::stream::Stream;

/// The node ids a joint may have, so at most four joints share a bus.
pub const NODE_IDS: RangeInclusive<u8> = 1..=4;

/// CAN ID step between the per-node streams of consecutive node ids.
pub const NODE_ID_STRIDE: u16 = 0x10;

/// The key under which a bad node id is reported (the daemon's
/// `[[joint]] node_id`).
const NODE_ID_KEY: &str = "joint.node_id";

/// The offset of node id `node_id` from node id 1, as a count of strides
/// and the data ID mask (`node_id` − 1; 0 for a bad node id, which the
/// callers have rejected).
const fn node_index(node_id: u8) -> u8 {
    node_id.saturating_sub(1)
}

impl ProtocolConfig {
    /// The node id (1..=4) whose CAN IDs and data IDs this configuration
    /// holds: 1 as loaded, another only when made by
    /// [`for_node`](Self::for_node).
    pub fn node_id(&self) -> u8 {
        self.node_id
    }

    /// The configuration the link of joint `node_id` (1..=4) uses: every
    /// [per-node](Stream::is_per_node) stream at the configured ID +
    /// [`NODE_ID_STRIDE`] × (`node_id` − 1) with the configured data ID list
    /// XOR (`node_id` − 1), the shared streams as configured, everything
    /// else unchanged. Node id 1's is `self` itself.
    ///
    /// Fails if `node_id` is outside 1..=4, if `self` was itself made by
    /// `for_node` (derive every joint's from the loaded `[bus]`
    /// configuration), or if a derived ID is not an 11-bit ID. The other
    /// rules are [`validate_nodes`](Self::validate_nodes)'s, over all
    /// joints of a bus. The node id is not part of the TOML: serialise the
    /// loaded configuration, not a derived one.
    pub fn for_node(&self, node_id: u8) -> Result<Self, Invalid> {
        self.check_loaded()?;
        check_node_id(node_id)?;
        let mut out = *self;
        out.node_id = node_id;
        for stream in Stream::ALL.into_iter().filter(|s| s.is_per_node()) {
            let id = self.node_stream_id(stream, node_id);
            *out.ids.get_mut(stream) = u16::try_from(id)
                .ok()
                .filter(|&id| id <= MAX_STANDARD_ID)
                .ok_or_else(|| {
                Invalid::new(
                    id_key(stream),
                    format!(
                        "0x{id:X} of node id {node_id} (0x{:03X} + 0x{NODE_ID_STRIDE:X} x {}) \
                             is not a standard 11-bit ID (max 0x7FF)",
                        self.id(stream),
                        node_index(node_id)
                    ),
                )
            })?;
            *out.data_ids.get_mut(stream) = self.node_data_ids(stream, node_id);
        }
        Ok(out)
    }

    /// Rejects a configuration made by `for_node`, which must not be the
    /// base of another joint's.
    pub(super) fn check_loaded(&self) -> Result<(), Invalid> {
        if self.node_id == 1 {
            return Ok(());
        }
        Err(Invalid::new(
            NODE_ID_KEY,
            format!(
                "this is node id {}'s configuration, made by for_node; derive and check \
                 every joint's from the [bus] configuration as loaded",
                self.node_id
            ),
        ))
    }

    /// CAN ID of `stream` on joint `node_id`, from the loaded
    /// configuration; may be beyond 11 bits (checked by the callers).
    fn node_stream_id(&self, stream: Stream, node_id: u8) -> u32 {
        let id = u32::from(self.id(stream));
        if stream.is_per_node() {
            id + u32::from(NODE_ID_STRIDE) * u32::from(node_index(node_id))
        } else {
            id
        }
    }

    /// Data ID list of `stream` on joint `node_id`. XOR with a constant
    /// keeps every difference between two entries, on which alone the
    /// detection of a flipped counter bit depends (the CRC is affine), so a
    /// list that keeps the CRC's error detection on node id 1 keeps it on
    /// every node id; `validate_nodes` checks every list all the same.
    fn node_data_ids(&self, stream: Stream, node_id: u8) -> DataIdList {
        let list = *self.data_ids(stream);
        if stream.is_per_node() {
            list.map(|d| d ^ node_index(node_id))
        } else {
            list
        }
    }

    /// Every stream of this configuration as it is (its own node id's).
    pub(super) fn own_endpoints(&self) -> Vec<Endpoint> {
        Stream::ALL
            .into_iter()
            .map(|stream| Endpoint {
                stream,
                node_id: stream.is_per_node().then_some(self.node_id),
                id: u32::from(self.id(stream)),
                data_ids: *self.data_ids(stream),
            })
            .collect()
    }

    /// Every stream on a bus with the joints `node_ids`: each joint's
    /// per-node streams, and the shared ones once (with the first joint's).
    pub(super) fn bus_endpoints(&self, node_ids: &[u8]) -> Vec<Endpoint> {
        let mut all = Vec::new();
        for (i, &node_id) in node_ids.iter().enumerate() {
            for stream in Stream::ALL {
                if stream.is_per_node() || i == 0 {
                    all.push(Endpoint {
                        stream,
                        node_id: stream.is_per_node().then_some(node_id),
                        id: self.node_stream_id(stream, node_id),
                        data_ids: self.node_data_ids(stream, node_id),
                    });
                }
            }
        }
        all
    }
}

/// Rejects a node id outside 1..=4.
fn check_node_id(node_id: u8) -> Result<(), Invalid> {
    if NODE_IDS.contains(&node_id) {
        return Ok(());
    }
    Err(Invalid::new(
        NODE_ID_KEY,
        format!("node id {node_id} is outside 1..=4"),
    ))
}

/// Rejects an empty set of node ids, a node id outside 1..=4 and one given
/// twice (two joints would send on the same IDs).
pub(super) fn check_node_set(node_ids: &[u8]) -> Result<(), Invalid> {
    if node_ids.is_empty() {
        return Err(Invalid::new(
            NODE_ID_KEY,
            "no node id: a bus carries at least one joint",
        ));
    }
    for (i, &node_id) in node_ids.iter().enumerate() {
        check_node_id(node_id)?;
        if node_ids[..i].contains(&node_id) {
            return Err(Invalid::new(
                NODE_ID_KEY,
                format!(
                    "node id {node_id} is given twice on one bus: both joints would send on \
                     the same CAN IDs"
                ),
            ));
        }
    }
    Ok(())
}
