//! A run recorded as MCAP (the log format of Foxglove, which PlotJuggler opens too),
//! written with the `mcap` crate.
//!
//! [`Recorder`] writes JSON messages (message encoding `json`) on channels whose schema is
//! the message type's JSON schema (encoding `jsonschema`, in the subset Foxglove reads:
//! [`json_schema`]), attachments and metadata records, in zstd-compressed chunks. A chunk
//! is closed and the file flushed to the operating system whenever the messages' log time
//! has advanced by the flush interval (1 s by default) and after every attachment and
//! metadata record, so that a file cut short (SIGKILL, a watchdog restart, a power cut
//! after the kernel wrote it) still reads up to its last flushed chunk. A complete file
//! ends with the summary (index, statistics).
//!
//! [`RunChannels`] is the layout of one run that `ehsd` and `ehs-sim compare` share:
//! `{prefix}/telemetry` (every period, [`ehs_telemetry::Telemetry`]), `{prefix}/events`
//! and `{prefix}/latency`. Each message's `log_time` is the run's own clock (the daemon's
//! control clock, simulated time on the sim backend; the offline simulation's time), its
//! `publish_time` the wall clock when it was written.
//!
//! Nothing here panics on bad input: a failing writer or an unencodable message is an
//! [`Error`]. The recorder does no real-time work: it belongs on a thread that may block.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::marker::PhantomData;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use mcap::records::{MessageHeader, Metadata};
use schemars::JsonSchema;
use serde::Serialize;

mod run;
mod schema;

pub use run::{RunChannels, config_record, run_metadata};
pub use schema::json_schema;

/// What went wrong writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP writer or the file beneath it failed.
    #[error("cannot write the MCAP recording: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A message could not be encoded as JSON.
    #[error("cannot encode a message as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// How a [`Recorder`] writes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Log time between flushes, ns (0: only at attachments, metadata and the end).
    pub flush_interval_ns: u64,
    /// Uncompressed chunk size at which a chunk is closed before its flush is due, bytes.
    pub chunk_size_bytes: u64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            flush_interval_ns: 1_000_000_000,
            chunk_size_bytes: 1 << 20,
        }
    }
}

/// A channel of messages of type `T`, added to one [`Recorder`].
#[derive(Debug)]
pub struct Channel<T> {
    id: u16,
    message: PhantomData<fn(&T)>,
}

/// Writes one MCAP file.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    options: Options,
    last_flush_ns: Option<u64>,
    sequence: u32,
}

impl Recorder<BufWriter<File>> {
    /// Creates (or truncates) the file at `path` and starts the recording.
    pub fn create(path: &Path, options: Options) -> Result<Self, Error> {
        // Never through a symbolic link: in a directory others can write, a planted link
        // would have the recorder truncate whatever it points at.
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .custom_flags(libc::O_NOFOLLOW)
            .open(path)
            .map_err(|source| Error::Create {
                path: path.display().to_string(),
                source,
            })?;
        Self::new(BufWriter::new(file), options)
    }
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording on `out` (writes the MCAP header).
    pub fn new(out: W, options: Options) -> Result<Self, Error> {
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Compress on the writing thread: no worker threads next to the control loop.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size_bytes))
            .create(out)?;
        Ok(Self {
            writer,
            options,
            last_flush_ns: None,
            sequence: 0,
        })
    }

    /// Adds the channel `topic` of `T` messages (JSON, with `T`'s [`json_schema`]).
    pub fn channel<T: JsonSchema>(&mut self, topic: &str) -> Result<Channel<T>, Error> {
        let schema = serde_json::to_vec(&json_schema::<T>())?;
        let schema_id = self
            .writer
            .add_schema(&T::schema_name(), "jsonschema", &schema)?;
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        Ok(Channel {
            id,
            message: PhantomData,
        })
    }

    /// Writes `message` on `channel` at `log_time_ns` (publish time: the wall clock now);
    /// flushes if the flush interval has passed in log time.
    pub fn write<T: Serialize>(
        &mut self,
        channel: &Channel<T>,
        log_time_ns: u64,
        message: &T,
    ) -> Result<(), Error> {
        let data = serde_json::to_vec(message)?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: wall_clock_ns(),
        };
        self.writer.write_to_known_channel(&header, &data)?;
        let last = *self.last_flush_ns.get_or_insert(log_time_ns);
        if log_time_ns < last {
            // A new run's clock (several runs in one file): count from its time.
            self.last_flush_ns = Some(log_time_ns);
        } else if self.options.flush_interval_ns > 0
            && log_time_ns - last >= self.options.flush_interval_ns
        {
            self.flush()?;
            self.last_flush_ns = Some(log_time_ns);
        }
        Ok(())
    }

    /// Writes a metadata record `name` (string keys and values), then flushes.
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<(), Error> {
        self.writer.write_metadata(&Metadata {
            name: name.into(),
            metadata: entries,
        })?;
        self.flush()
    }

    /// Attaches a file's content as `name` (`media_type`, e.g. `application/toml`) at
    /// `log_time_ns`, then flushes.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), Error> {
        self.writer.attach(&mcap::Attachment {
            log_time: log_time_ns,
            create_time: wall_clock_ns(),
            name: name.into(),
            media_type: media_type.into(),
            data: data.into(),
        })?;
        self.flush()
    }

    /// Closes the open chunk and flushes the file to the operating system.
    pub fn flush(&mut self) -> Result<(), Error> {
        self.writer.flush()?;
        Ok(())
    }

    /// Ends the recording: the last chunk, the summary and the footer; flushes.
    pub fn finish(mut self) -> Result<(), Error> {
        self.writer.finish()?;
        let mut out = self.writer.into_inner();
        out.flush().map_err(mcap::McapError::from)?;
        Ok(())
    }
}

/// A time in seconds as MCAP's nanoseconds (negative and NaN give 0, beyond u64 saturates).
pub fn log_time_ns(t_s: f64) -> u64 {
    // `as` saturates and maps NaN to 0.
    (t_s * 1e9).round() as u64
}

/// The wall clock, ns since the Unix epoch (0 if the clock is before it).
pub fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// SHA-256 of `data`, lower-case hex.
pub fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest as _;
    sha2::Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod tests;
