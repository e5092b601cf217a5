//! The rules a configuration must meet (`docs/protocol.md`,
//! "Configuration"): scalars in range, consistent timing, and the ID and
//! data ID rules of [`super::rules`] over one joint's streams or over all
//! joints of a bus.

use super::ProtocolConfig;
use super::nodes::check_node_set;
use super::rules;

/// A rejected configuration value (the workspace's one validation error): its dotted
/// TOML key, e.g. `bus.ids.sensor`, and why.
pub use ehs_invalid::Invalid;

impl ProtocolConfig {
    /// Checks every rule of `docs/protocol.md` ("Configuration") on this
    /// configuration's own streams (one joint's: node id 1's as loaded) and
    /// returns the first violation.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.validate_scalars()?;
        rules::check(&self.own_endpoints())?;
        self.validate_timing()?;
        self.validate_window()
    }

    /// Checks the joints `node_ids` (each 1..=4, at least one, none twice)
    /// on one bus: the rules of [`validate`](Self::validate) over the
    /// streams of every joint as [`for_node`](Self::for_node) derives them
    /// and the shared streams, so that no two IDs collide, every ID is an
    /// 11-bit ID, every e-stop of any joint wins arbitration against every
    /// other frame and the control frames against the heartbeats, and no
    /// two data ID lists are equal at any counter. Call it on the loaded
    /// configuration, once per bus, with the node ids of the joints on it.
    pub fn validate_nodes(&self, node_ids: &[u8]) -> Result<(), Invalid> {
        self.check_loaded()?;
        check_node_set(node_ids)?;
        self.validate_scalars()?;
        rules::check(&self.bus_endpoints(node_ids))?;
        self.validate_timing()?;
        self.validate_window()
    }

    fn validate_scalars(&self) -> Result<(), Invalid> {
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
        Ok(())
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
