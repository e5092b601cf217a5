//! The black box: the last `[safety] black_box_cycles` periods, written to a new file in
//! `[safety] black_box_dir` whenever a fault or an e-stop latches, and listed as this
//! daemon's for the disk cap (which keeps it while the fault is latched and for
//! `[telemetry] keep_fault_s`).

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use ehs_config::Config;
use tracing::info;

use super::Sink;
use super::disk_cap::Ledger;
use super::row::RowWriter;
use ehs_loop::joints::MAX_JOINTS;
use ehs_loop::telemetry::{CycleRecord, StateCode};

/// The black box of a run.
pub struct BlackBox {
    /// The last periods' records, every joint's.
    last: VecDeque<CycleRecord>,
    /// Each joint's state in its newest record.
    states: [StateCode; MAX_JOINTS],
    /// The joints' names.
    joints: Vec<String>,
    /// Seconds since the epoch when the run started: the names of this run's files.
    run_s: u64,
    ledger: Ledger,
}

impl BlackBox {
    /// Checks that `[safety] black_box_dir` can be written (creating it if need be); its
    /// files are listed in `ledger`.
    pub fn open(config: &Config, ledger: Ledger) -> Result<Self> {
        let dir = Path::new(&config.safety.black_box_dir);
        check_writable(dir).with_context(|| {
            format!(
                "[safety] black_box_dir {}: cannot write there",
                dir.display()
            )
        })?;
        let run_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Ok(Self {
            last: VecDeque::with_capacity(
                config.safety.black_box_cycles as usize * config.joints().len(),
            ),
            states: [StateCode::Disabled; MAX_JOINTS],
            joints: super::joint_names(config),
            run_s,
            ledger,
        })
    }

    /// Writes the periods kept into a new file; its path.
    fn write(&self, trigger: &CycleRecord, dir: &Path) -> Result<PathBuf> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let stem = format!(
            "blackbox-{}-{:.3}-E{}",
            self.run_s, trigger.t_s, trigger.fault_code
        );
        let (file, path) = create_new(dir, &stem)?;
        let mut csv = RowWriter::new(file, self.joints.clone());
        for r in &self.last {
            csv.write(r)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        csv.flush()
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }
}

impl Sink for BlackBox {
    fn name(&self) -> &'static str {
        "black box"
    }

    fn take(&mut self, record: &CycleRecord, config: &Config) -> Result<()> {
        // The last `black_box_cycles` periods of every joint (a reload may change the
        // count).
        let keep = (config.safety.black_box_cycles as usize).max(1) * self.joints.len().max(1);
        while self.last.len() >= keep {
            self.last.pop_front();
        }
        self.last.push_back(*record);
        let state = &mut self.states[usize::from(record.joint).min(MAX_JOINTS - 1)];
        let latched_now = record.state.latched() && record.state != *state;
        *state = record.state;
        // One file per stop: when the first joint latches (the others' latching in the
        // same stop is in its rows).
        let others_latched = self
            .states
            .iter()
            .enumerate()
            .any(|(i, s)| i != usize::from(record.joint) && s.latched());
        if latched_now && !others_latched {
            let path = self.write(record, Path::new(&config.safety.black_box_dir))?;
            info!(path = %path.display(), "black box written");
            self.ledger.fault(&path, record.t_s);
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

/// `DIR/STEM.csv`, or `DIR/STEM-N.csv` for the first N that does not exist yet: a black
/// box never overwrites another.
fn create_new(dir: &Path, stem: &str) -> Result<(File, PathBuf)> {
    for n in 0u32.. {
        let name = match n {
            0 => format!("{stem}.csv"),
            n => format!("{stem}-{n}.csv"),
        };
        let path = dir.join(name);
        match OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(file) => return Ok((file, path)),
            Err(e) if e.kind() == ErrorKind::AlreadyExists => {}
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", path.display())),
        }
    }
    unreachable!("u32 names exhausted")
}

/// Creates `dir` if need be and a file in it, removed again.
fn check_writable(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let probe = dir.join(format!(".ehsd-write-check-{}", std::process::id()));
    OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&probe)?;
    std::fs::remove_file(&probe)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn black_boxes_of_the_same_name_never_overwrite_each_other() {
        let dir = tempfile::tempdir().unwrap();
        let (_, a) = create_new(dir.path(), "blackbox-1-0.500-E401").unwrap();
        let (_, b) = create_new(dir.path(), "blackbox-1-0.500-E401").unwrap();
        assert_ne!(a, b);
        assert!(
            b.ends_with("blackbox-1-0.500-E401-1.csv"),
            "{}",
            b.display()
        );
    }

    #[test]
    fn an_unwritable_black_box_dir_is_refused_at_start_up() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a-file");
        std::fs::write(&file, "").unwrap();
        let mut config = Config::default();
        config.safety.black_box_dir = file.join("blackbox").display().to_string();
        let e = BlackBox::open(&config, Ledger::new(&config))
            .err()
            .expect("refused");
        assert!(format!("{e:#}").contains("black_box_dir"), "{e:#}");
    }
}
