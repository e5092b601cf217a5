//! Bus configuration: CAN IDs, E2E data ID lists, scaling and timing.
//!
//! This is the daemon's TOML `[bus]` section, one file per subsection
//! ([`ids`], [`data_ids`], [`timing`]), the per-joint IDs derived from it
//! ([`nodes`]) and the rules in [`validate`] and [`rules`]. Every key
//! except `rated_current_a` has a documented default; unknown keys are
//! rejected.

mod data_ids;
mod ids;
mod nodes;
mod per_stream;
mod rules;
mod timing;
mod validate;

#[cfg(test)]
mod tests;

use core::time::Duration;

use serde::{Deserialize, Serialize};

use crate::stream::Stream;

pub use data_ids::{DataIdList, DataIds};
pub use ids::{MAX_STANDARD_ID, MessageIds};
pub use nodes::{NODE_ID_STRIDE, NODE_IDS};
pub use per_stream::PerStream;
pub use timing::Timing;
pub use validate::Invalid;

const fn default_max_delta_counter() -> u8 {
    3
}

const fn default_resync_frames() -> u8 {
    2
}

const fn default_stray_interval_frames() -> u8 {
    16
}

const fn default_node_id() -> u8 {
    1
}

/// The protocol configuration (the daemon's `[bus]` section).
///
/// As loaded it is node id 1's, and the base of the others':
/// [`for_node`](Self::for_node) derives the configuration a joint's link
/// uses, [`validate_nodes`](Self::validate_nodes) checks the joints of one
/// bus together.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolConfig {
    /// Rated valve coil current, A: the set point 16384 = 100 % of this.
    /// Required (no default): it must match the valve node's own setting.
    pub rated_current_a: f64,
    /// Largest accepted alive-counter step (AUTOSAR MaxDeltaCounter): steps
    /// 2..=this are `OkSomeLost`, larger ones `WrongSequence`. 1..=14 and at
    /// most every cyclic stream's timeout in periods; default 3 (up to 2
    /// lost frames in a row, the 3 ms timeouts at 1 kHz).
    #[serde(default = "default_max_delta_counter")]
    pub max_delta_counter: u8,
    /// In-sequence frames needed after a confirmed jump (a `WrongSequence`
    /// frame continued by the next one) before a stream is trusted again.
    /// 0..=15, default 2.
    #[serde(default = "default_resync_frames")]
    pub resync_frames: u8,
    /// In-sequence frames needed since the last frame outside the window
    /// before another one is tolerated as a stray (the reference stays);
    /// sooner, it becomes the reference and the stream re-synchronises, so
    /// that a second sender on the ID is never followed. 1..=255, default 16.
    #[serde(default = "default_stray_interval_frames")]
    pub stray_interval_frames: u8,
    /// CAN IDs.
    #[serde(default)]
    pub ids: MessageIds,
    /// E2E data ID lists.
    #[serde(default)]
    pub data_ids: DataIds,
    /// Periods and timeouts.
    #[serde(default)]
    pub timing: Timing,
    /// The joint whose IDs and data IDs `ids` and `data_ids` are: 1 as
    /// loaded, another only in a configuration made by `for_node`. Not part
    /// of the TOML.
    #[serde(skip, default = "default_node_id")]
    node_id: u8,
}

impl ProtocolConfig {
    /// All defaults, with the given rated valve current (A).
    pub fn new(rated_current_a: f64) -> Self {
        Self {
            rated_current_a,
            max_delta_counter: default_max_delta_counter(),
            resync_frames: default_resync_frames(),
            stray_interval_frames: default_stray_interval_frames(),
            ids: MessageIds::default(),
            data_ids: DataIds::default(),
            timing: Timing::default(),
            node_id: default_node_id(),
        }
    }

    /// CAN ID of a stream.
    pub fn id(&self, stream: Stream) -> u16 {
        *self.ids.get(stream)
    }

    /// Data ID list of a stream.
    pub fn data_ids(&self, stream: Stream) -> &DataIdList {
        self.data_ids.get(stream)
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
}
