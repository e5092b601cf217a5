//! The live stream to PlotJuggler (`[telemetry] stream_udp`, `stream_hz`): the telemetry
//! message of every kept period as one UDP datagram (`ehs-stream`). A send that fails
//! (nobody listening) is counted and the first one logged; the stream never fails the
//! run. With several joints a period's records go as one datagram, each joint's keys
//! prefixed `NAME.` (`timestamp` bare); one joint keeps the bare keys.

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_stream::Outcome;
use ehs_telemetry::Telemetry;
use tracing::{info, warn};

use super::Sink;
use ehs_loop::telemetry::CycleRecord;

/// The stream being sent.
pub struct LiveStream {
    stream: ehs_stream::Stream,
    warned: bool,
    /// The joints' names (empty for one joint: no prefix) and their messages of the
    /// period under way.
    joints: Vec<(String, Option<Telemetry>)>,
}

impl LiveStream {
    /// Opens the configured stream (the host resolved now).
    pub fn open(config: &Config) -> Result<Self> {
        let t = &config.telemetry;
        let stream = ehs_stream::Stream::open(&t.stream_udp, t.stream_hz).context(
            "[telemetry] stream_udp (under systemd/ehsd.service, install the drop-in systemd/ehsd-stream.conf)",
        )?;
        warn!(
            target = %stream.target(),
            rate_hz = t.stream_hz,
            "live telemetry stream to {}: unauthenticated, it carries the joint's movement in clear",
            stream.target()
        );
        let names = super::joint_names(config);
        let several = names.len() > 1;
        Ok(Self {
            stream,
            warned: false,
            joints: names
                .into_iter()
                .map(|n| (if several { n } else { String::new() }, None))
                .collect(),
        })
    }
}

impl Sink for LiveStream {
    fn name(&self) -> &'static str {
        "UDP stream"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        let joint = usize::from(record.joint);
        let Some(slot) = self.joints.get_mut(joint) else {
            return Ok(());
        };
        slot.1 = Some(record.message());
        // The period's last joint sends them all.
        if joint + 1 < self.joints.len() {
            return Ok(());
        }
        let messages: Vec<(&str, Telemetry)> = self
            .joints
            .iter_mut()
            .filter_map(|(name, m)| m.take().map(|m| (name.as_str(), m)))
            .collect();
        if let Outcome::Failed(e) = self.stream.offer_joints(record.t_s, &messages)
            && !self.warned
        {
            self.warned = true;
            warn!(
                target = %self.stream.target(),
                "live stream: send failed ({e}); further failures are only counted"
            );
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        let c = self.stream.counters();
        info!(
            sent = c.sent,
            send_errors = c.send_errors,
            "live stream ended"
        );
        Ok(())
    }

    fn report(&self) -> Option<serde_json::Value> {
        let c = self.stream.counters();
        Some(serde_json::json!({
            "target": self.stream.target().to_string(),
            "sent": c.sent,
            "send_errors": c.send_errors,
        }))
    }
}
