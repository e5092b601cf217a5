//! The live stream to PlotJuggler (`[telemetry] stream_udp`, `stream_hz`): the telemetry
//! message of every kept period as one UDP datagram (`ehs-stream`). A send that fails
//! (nobody listening) is counted and the first one logged; the stream never fails the
//! run.

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_stream::Outcome;
use tracing::{info, warn};

use super::Sink;
use ehs_loop::telemetry::CycleRecord;

/// The stream being sent.
pub struct LiveStream {
    stream: ehs_stream::Stream,
    warned: bool,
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
        Ok(Self {
            stream,
            warned: false,
        })
    }
}

impl Sink for LiveStream {
    fn name(&self) -> &'static str {
        "UDP stream"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        if let Outcome::Failed(e) = self.stream.offer(record.t_s, &record.message())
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
