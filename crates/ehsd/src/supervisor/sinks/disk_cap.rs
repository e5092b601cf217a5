//! The disk cap (`[telemetry] disk_cap_mb`): the run files this daemon wrote (the
//! telemetry CSV, the MCAP recordings, the black boxes) kept under the cap, the oldest
//! finished ones removed first (`ehs-retention`). Each writer puts the files it creates on
//! the daemon's own list through the [`Ledger`]; a file that is not on it is never
//! counted nor removed. A black box is kept while its fault is latched and for
//! `[telemetry] keep_fault_s` after it. The running files count against the cap: the
//! room they leave the running CSV is handed to it, which stops like on a full disk when
//! it would pass it. Swept at start-up and every 10 s of the run; a sweep that fails
//! follows the sink rule.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};

use ehs_config::Config;
use ehs_retention::{Claim, Fault, Manifest, Owner, Policy, RunFile};
use tracing::{info, warn};

use super::Sink;
use ehs_loop::telemetry::{CycleRecord, StateCode};

/// Time between sweeps while running, s (on the records' clock).
const SWEEP_EVERY_S: f64 = 10.0;

/// This daemon's list of the run files it writes (with a cap configured) and the room
/// the cap leaves the running CSV: what the writers of run files need of the cap.
#[derive(Clone)]
pub struct Ledger {
    list: Option<Listed>,
    csv_room: Arc<AtomicU64>,
}

/// The list of a daemon with a cap.
#[derive(Clone)]
struct Listed {
    manifest: Manifest,
    /// This run, as its files are listed: the start's Unix time in ms and the process id.
    run: String,
    cap_mb: f64,
    cap_bytes: u64,
}

impl Ledger {
    /// The ledger of `config`: with a `disk_cap_mb`, the list in `[safety] black_box_dir`
    /// of the daemon known by its control socket (`[daemon] socket_path`: the same across
    /// its restarts, one daemon per socket); without one, no list and no limit.
    pub fn new(config: &Config) -> Self {
        let t = &config.telemetry;
        let list = (t.disk_cap_mb > 0.0).then(|| {
            let owner = Owner::new(Path::new(&config.daemon.socket_path));
            let start_ms = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_millis());
            Listed {
                manifest: Manifest::new(Path::new(&config.safety.black_box_dir), owner),
                run: format!("{start_ms}-{}", std::process::id()),
                cap_mb: t.disk_cap_mb,
                // MB as 10^6 bytes; `as` saturates.
                cap_bytes: (t.disk_cap_mb * 1e6) as u64,
            }
        });
        let room = list.as_ref().map_or(u64::MAX, |l| l.cap_bytes);
        Self {
            list,
            csv_room: Arc::new(AtomicU64::new(room)),
        }
    }

    /// Lists `path`, just created and being written.
    pub fn writing(&self, path: &Path) {
        self.with_list(path, |l| l.manifest.claim(path, &l.run, Claim::Writing));
    }

    /// Lists `path`, a finished black box of the fault that latched at `t_s` (the run's
    /// clock), written now.
    pub fn fault(&self, path: &Path, t_s: f64) {
        let fault = Claim::Fault(Fault {
            at: SystemTime::now(),
            t_s,
        });
        self.with_list(path, |l| l.manifest.claim(path, &l.run, fault));
    }

    /// Records that `path`, listed when created, is finished.
    pub fn finished(&self, path: &Path) {
        self.with_list(path, |l| l.manifest.finish(path));
    }

    /// Runs `f` on the list, if there is one; a failure is a warning (the file is then
    /// never removed by the cap).
    fn with_list(&self, path: &Path, f: impl FnOnce(&Listed) -> Result<(), ehs_retention::Error>) {
        if let Some(Err(e)) = self.list.as_ref().map(f) {
            warn!(
                path = %path.display(),
                "disk cap: {e}: the cap will never remove {}",
                path.display()
            );
        }
    }

    /// The error of a running CSV that would hold `bytes`, if that is over the room the
    /// cap leaves it (like a full disk's).
    pub fn csv_over_cap(&self, bytes: u64) -> Option<io::Error> {
        let room = self.csv_room.load(Ordering::Relaxed);
        let l = self.list.as_ref().filter(|_| bytes > room)?;
        Some(io::Error::new(
            io::ErrorKind::StorageFull,
            format!(
                "over the disk cap ([telemetry] disk_cap_mb = {} MB, {} bytes): this run's \
                 files leave the running CSV {room} bytes, it would hold {bytes}",
                l.cap_mb, l.cap_bytes
            ),
        ))
    }
}

/// The cap and what it has done.
pub struct DiskCap {
    list: Listed,
    csv_room: Arc<AtomicU64>,
    /// `[telemetry] csv_path` (empty: none).
    csv: String,
    keep_fault: Duration,
    /// A fault or e-stop latched since this record time, s.
    latched_since_t_s: Option<f64>,
    next_sweep_s: f64,
    removed_files: u64,
    removed_bytes: u64,
    kept_bytes: u64,
    /// The black boxes kept for a fault that the last sweep would have removed otherwise.
    fault_kept: Vec<RunFile>,
    /// Those last logged.
    told_fault_kept: Vec<PathBuf>,
    warned: bool,
}

impl DiskCap {
    /// The configured cap (`None` without one), swept once now.
    pub fn open(config: &Config, ledger: &Ledger) -> Result<Option<Self>> {
        let Some(list) = ledger.list.clone() else {
            return Ok(None);
        };
        let t = &config.telemetry;
        let mut cap = Self {
            list,
            csv_room: Arc::clone(&ledger.csv_room),
            csv: t.csv_path.clone(),
            keep_fault: Duration::try_from_secs_f64(t.keep_fault_s).unwrap_or(Duration::MAX),
            latched_since_t_s: None,
            next_sweep_s: SWEEP_EVERY_S,
            removed_files: 0,
            removed_bytes: 0,
            kept_bytes: 0,
            fault_kept: Vec::new(),
            told_fault_kept: Vec::new(),
            warned: false,
        };
        cap.sweep().context("[telemetry] disk_cap_mb")?;
        Ok(Some(cap))
    }

    /// Removes the oldest finished files over the cap; hands the running CSV its room;
    /// says when the cap is over because of the black boxes kept or the running files.
    fn sweep(&mut self) -> Result<()> {
        let cap_bytes = self.list.cap_bytes;
        let policy = Policy {
            cap_bytes,
            run: &self.list.run,
            now: SystemTime::now(),
            keep_fault: self.keep_fault,
            latched_since_t_s: self.latched_since_t_s,
        };
        let s = ehs_retention::sweep(&self.list.manifest, &policy)?;
        for r in &s.removed {
            info!(path = %r.path.display(), bytes = r.bytes, "disk cap: removed the oldest run file");
        }
        for path in &s.replaced {
            warn!(
                path = %path.display(),
                "disk cap: {} is no longer the file this daemon wrote (another inode, size, \
                 time or owner): left alone and taken off its list",
                path.display()
            );
        }
        if s.unreadable_lines > 0 {
            warn!(
                list = %self.list.manifest.path().display(),
                "disk cap: {} unreadable lines of its list left out (their files are never removed)",
                s.unreadable_lines
            );
        }
        self.removed_files += s.removed.len() as u64;
        self.removed_bytes += s.removed.iter().map(|r| r.bytes).sum::<u64>();
        self.kept_bytes = s.kept_bytes;
        let csv = (!self.csv.is_empty()).then(|| ehs_retention::absolute(Path::new(&self.csv)));
        let others: u64 = s
            .running
            .iter()
            .filter(|f| Some(&f.path) != csv.as_ref())
            .map(|f| f.bytes)
            .sum();
        self.csv_room
            .store(cap_bytes.saturating_sub(others), Ordering::Relaxed);
        let running: u64 = s.running.iter().map(|f| f.bytes).sum();
        if running > cap_bytes && !self.warned {
            self.warned = true;
            warn!(
                running_bytes = running,
                cap_bytes, "disk cap: this run's running files are over the cap"
            );
        }
        self.fault_kept = s.fault_kept;
        self.tell_fault_kept();
        Ok(())
    }

    /// Logs the black boxes kept for a fault although over the cap, when they change.
    fn tell_fault_kept(&mut self) {
        let paths: Vec<PathBuf> = self.fault_kept.iter().map(|f| f.path.clone()).collect();
        if paths == self.told_fault_kept {
            return;
        }
        if !paths.is_empty() {
            let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
            warn!(
                kept_bytes = self.kept_bytes,
                cap_bytes = self.list.cap_bytes,
                "disk cap: over the cap ({} bytes kept, cap {} bytes) because of {} black \
                 box(es) of a fault ({} bytes), kept while it is latched and for keep_fault_s = \
                 {} s after it: {}",
                self.kept_bytes,
                self.list.cap_bytes,
                paths.len(),
                self.fault_kept.iter().map(|f| f.bytes).sum::<u64>(),
                self.keep_fault.as_secs_f64(),
                names.join(", ")
            );
        }
        self.told_fault_kept = paths;
    }
}

impl Sink for DiskCap {
    fn name(&self) -> &'static str {
        "disk cap"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        let latched = matches!(record.state, StateCode::Faulted | StateCode::EStopped);
        self.latched_since_t_s = match (latched, self.latched_since_t_s) {
            (false, _) => None,
            (true, None) => Some(record.t_s),
            (true, since) => since,
        };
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
            "cap_bytes": self.list.cap_bytes,
            "kept_bytes": self.kept_bytes,
            "removed_files": self.removed_files,
            "removed_bytes": self.removed_bytes,
            "fault_kept_files": self.fault_kept.len(),
            "fault_kept_bytes": self.fault_kept.iter().map(|f| f.bytes).sum::<u64>(),
        }))
    }
}
