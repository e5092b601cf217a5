//! The layout of one run, shared by `ehsd` and `ehs-sim compare`: its channels, its
//! metadata and its configuration.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use ehs_telemetry::{Event, LatencyStats, SCHEMA_VERSION, Telemetry};

use crate::{Channel, Error, Recorder, sha256_hex, wall_clock_ns};

/// One run's channels: `{prefix}/telemetry`, `{prefix}/events`, `{prefix}/latency`
/// (the daemon's prefix is empty: `/telemetry`, ...).
#[derive(Debug)]
pub struct RunChannels {
    /// Every period.
    pub telemetry: Channel<Telemetry>,
    /// State changes, faults, operator commands, reloads, sink failures.
    pub events: Channel<Event>,
    /// The latency statistics, once at the end.
    pub latency: Channel<LatencyStats>,
}

impl RunChannels {
    /// Adds the channels of a run under `prefix` (empty, or `/name`).
    pub fn add<W: Write + Seek>(recorder: &mut Recorder<W>, prefix: &str) -> Result<Self, Error> {
        Ok(Self {
            telemetry: recorder.channel(&format!("{prefix}/telemetry"))?,
            events: recorder.channel(&format!("{prefix}/events"))?,
            latency: recorder.channel(&format!("{prefix}/latency"))?,
        })
    }
}

/// The entries of the `run` metadata record: `tool` and its `version`, the messages'
/// `schema_version`, the recorder's versions, `started_unix_ns` (the wall clock now, to
/// place the run's log times), and `extra` (e.g. the backend, the command line).
pub fn run_metadata(
    tool: &str,
    version: &str,
    extra: impl IntoIterator<Item = (String, String)>,
) -> BTreeMap<String, String> {
    let mut m: BTreeMap<String, String> = [
        ("tool", tool.to_owned()),
        ("version", version.to_owned()),
        ("schema_version", SCHEMA_VERSION.to_string()),
        (
            "recorder",
            format!(
                "ehs-mcap {} ({})",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ),
        ),
        ("started_unix_ns", wall_clock_ns().to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    m.extend(extra);
    m
}

/// Records a configuration file: its content as the attachment `path`
/// (`application/toml`) at `log_time_ns`, and a `config` metadata record with its `path`,
/// `sha256`, `reason` (`start`, `reload`) and `log_time_ns`.
pub fn config_record<W: Write + Seek>(
    recorder: &mut Recorder<W>,
    path: &str,
    content: &[u8],
    log_time_ns: u64,
    reason: &str,
) -> Result<(), Error> {
    recorder.attach(path, "application/toml", log_time_ns, content)?;
    let entries = [
        ("path", path.to_owned()),
        ("sha256", sha256_hex(content)),
        ("reason", reason.to_owned()),
        ("log_time_ns", log_time_ns.to_string()),
    ];
    recorder.metadata(
        "config",
        entries
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .collect(),
    )
}
