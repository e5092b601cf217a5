//! `cargo xtask daemon-check --sinks`: the daemon's timed run with both telemetry sinks
//! of docs/telemetry.md on, the MCAP recording and the live UDP stream (to a listener of
//! this process on the loopback), so that their effect on the timing ratios is measured
//! in the same minute as cyclictest.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::Context as _;

/// Stream rate asked of the daemon, Hz (the default of `[telemetry] stream_hz`).
pub const STREAM_HZ: f64 = 200.0;

/// The sinks of one run: the config that turns them on, the recording's path and the
/// stream's listener.
pub struct Sinks {
    /// The config given to ehsd: the checked one with `[telemetry] stream_udp` set.
    pub config: PathBuf,
    /// Where ehsd records the run (`ehsd --mcap`).
    pub mcap: PathBuf,
    received: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    listener: JoinHandle<()>,
}

impl Sinks {
    /// Writes `out/sinks.toml` (`config` with the stream to a new loopback listener)
    /// and starts counting the datagrams that arrive.
    pub fn start(config: &Path, out: &Path) -> anyhow::Result<Self> {
        let socket = UdpSocket::bind("127.0.0.1:0").context("cannot bind a UDP listener")?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        let target = socket.local_addr()?;
        let text = std::fs::read_to_string(config)
            .with_context(|| format!("cannot read {}", config.display()))?;
        let mut table: toml::Table =
            toml::from_str(&text).with_context(|| format!("{}", config.display()))?;
        let telemetry = table
            .entry("telemetry")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .context("[telemetry] is not a table")?;
        telemetry.insert("stream_udp".into(), target.to_string().into());
        telemetry.insert("stream_hz".into(), STREAM_HZ.into());
        let with_sinks = out.join("sinks.toml");
        std::fs::write(&with_sinks, toml::to_string(&table)?)
            .with_context(|| format!("cannot write {}", with_sinks.display()))?;
        let (received, stop) = (
            Arc::new(AtomicU64::new(0)),
            Arc::new(AtomicBool::new(false)),
        );
        let listener = {
            let (received, stop) = (received.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 65536];
                while !stop.load(Ordering::Relaxed) {
                    if socket.recv(&mut buf).is_ok() {
                        received.fetch_add(1, Ordering::Relaxed);
                    }
                }
            })
        };
        // A recording of an earlier check is replaced, not appended to.
        let mcap = out.join("run.mcap");
        let _ = std::fs::remove_file(&mcap);
        Ok(Self {
            config: with_sinks,
            mcap,
            received,
            stop,
            listener,
        })
    }

    /// Stops the listener; one line on what the sinks did in the run of `summary`.
    pub fn finish(self, summary: &serde_json::Value, duration_s: f64) -> String {
        // Until every datagram sent has arrived (loopback), or 2 s: what is missing
        // then is reported, not waited for.
        let sent = summary["sinks"]["UDP stream"]["sent"].as_u64().unwrap_or(0);
        let deadline = std::time::Instant::now() + Duration::from_secs(2);
        while self.received.load(Ordering::Relaxed) < sent && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.listener.join();
        let received = self.received.load(Ordering::Relaxed);
        let size = std::fs::metadata(&self.mcap).map_or(0, |m| m.len());
        let sinks = &summary["sinks"];
        format!(
            "MCAP {} ({:.2} MB, {} messages); stream: {received} datagrams received of {} \
             sent, {:.0} expected at {STREAM_HZ} Hz; sink failures {}",
            self.mcap.display(),
            size as f64 / 1e6,
            sinks["MCAP recording"]["messages"],
            sinks["UDP stream"]["sent"],
            duration_s * STREAM_HZ,
            summary["sink_failures"]
        )
    }
}
