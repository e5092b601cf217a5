//! The disk cap (`[telemetry] disk_cap_mb`): the telemetry CSV, the MCAP recordings
//! (every run of `mcap_path`'s pattern) and the black boxes kept under the cap, the
//! oldest removed first, never a running file; swept at start-up and every 10 s of the
//! run (`ehs-retention`). A sweep that fails follows the sink rule.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_retention::{Kind, RunPath};
use tracing::{info, warn};

use super::Sink;
use crate::telemetry::CycleRecord;

/// Time between sweeps while running, s (on the records' clock).
const SWEEP_EVERY_S: f64 = 10.0;

/// The cap and what it has removed.
pub struct DiskCap {
    cap_bytes: u64,
    kinds: Vec<Kind>,
    running: Vec<PathBuf>,
    next_sweep_s: f64,
    removed_files: u64,
    removed_bytes: u64,
    kept_bytes: u64,
    warned: bool,
}

impl DiskCap {
    /// The configured cap (`None` without one), swept once now: `mcap` is the
    /// recordings' pattern, `mcap_file` this run's (running, with the CSV).
    pub fn open(
        config: &Config,
        mcap: Option<&RunPath>,
        mcap_file: Option<&Path>,
    ) -> Result<Option<Self>> {
        let t = &config.telemetry;
        if t.disk_cap_mb == 0.0 {
            return Ok(None);
        }
        let mut kinds = vec![Kind::new(&config.safety.black_box_dir, "blackbox-*.csv")?];
        let mut running = Vec::new();
        if !t.csv_path.is_empty() {
            kinds.push(Kind::file(Path::new(&t.csv_path))?);
            running.push(PathBuf::from(&t.csv_path));
        }
        if let Some(m) = mcap {
            kinds.push(m.kind()?);
        }
        running.extend(mcap_file.map(Path::to_path_buf));
        let mut cap = Self {
            // MB as 10^6 bytes; `as` saturates.
            cap_bytes: (t.disk_cap_mb * 1e6) as u64,
            kinds,
            running,
            next_sweep_s: SWEEP_EVERY_S,
            removed_files: 0,
            removed_bytes: 0,
            kept_bytes: 0,
            warned: false,
        };
        cap.sweep().context("[telemetry] disk_cap_mb")?;
        Ok(Some(cap))
    }

    /// Removes the oldest files over the cap; warns once if the running files alone are
    /// over it.
    fn sweep(&mut self) -> Result<()> {
        let running: Vec<&Path> = self.running.iter().map(PathBuf::as_path).collect();
        let s = ehs_retention::sweep(self.cap_bytes, &self.kinds, &running)?;
        for r in &s.removed {
            info!(path = %r.path.display(), bytes = r.bytes, "disk cap: removed the oldest run file");
        }
        self.removed_files += s.removed.len() as u64;
        self.removed_bytes += s.removed.iter().map(|r| r.bytes).sum::<u64>();
        self.kept_bytes = s.kept_bytes;
        if s.over_cap && !self.warned {
            self.warned = true;
            warn!(
                kept_bytes = s.kept_bytes,
                cap_bytes = self.cap_bytes,
                "disk cap: this run's own files are over the cap (they are never removed)"
            );
        }
        Ok(())
    }
}

impl Sink for DiskCap {
    fn name(&self) -> &'static str {
        "disk cap"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        if record.t_s >= self.next_sweep_s {
            self.next_sweep_s = record.t_s + SWEEP_EVERY_S;
            self.sweep()?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }

    fn report(&self) -> Option<serde_json::Value> {
        Some(serde_json::json!({
            "cap_bytes": self.cap_bytes,
            "kept_bytes": self.kept_bytes,
            "removed_files": self.removed_files,
            "removed_bytes": self.removed_bytes,
        }))
    }
}
