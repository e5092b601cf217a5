//! The telemetry CSV (`[telemetry] csv_path`): every period, one row. It counts against
//! the disk cap: a write that would take it past the room the cap leaves it fails as on
//! a full disk (the sink rule then stops it).

use std::fs::File;
use std::io::{self, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ehs_config::Config;

use super::Sink;
use super::disk_cap::Ledger;
use super::row::RowWriter;
use ehs_loop::telemetry::CycleRecord;

/// The telemetry CSV being written.
pub struct TelemetryCsv {
    csv: RowWriter<Capped>,
    path: PathBuf,
    ledger: Ledger,
}

/// The file, refusing a write that would take it past the room the disk cap leaves it.
struct Capped {
    file: File,
    written: u64,
    ledger: Ledger,
}

impl Write for Capped {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if let Some(e) = self.ledger.csv_over_cap(self.written + buf.len() as u64) {
            return Err(e);
        }
        let n = self.file.write(buf)?;
        self.written += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl TelemetryCsv {
    /// Creates the configured file (its directory exists: `supervisor::dirs`), never
    /// through a symbolic link, listed in `ledger`; `None` when none is configured.
    pub fn open(config: &Config, ledger: Ledger) -> Result<Option<Self>> {
        let path = match config.telemetry.csv_path.as_str() {
            "" => return Ok(None),
            path => Path::new(path),
        };
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .custom_flags(nix::fcntl::OFlag::O_NOFOLLOW.bits())
            .open(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        ledger.writing(path);
        let capped = Capped {
            file,
            written: 0,
            ledger: ledger.clone(),
        };
        Ok(Some(Self {
            csv: RowWriter::new(capped, super::joint_names(config)),
            path: path.to_path_buf(),
            ledger,
        }))
    }
}

impl Sink for TelemetryCsv {
    fn name(&self) -> &'static str {
        "telemetry CSV"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        self.csv
            .write(record)
            .context("cannot write the telemetry CSV")
    }

    fn finish(&mut self) -> Result<()> {
        self.csv.flush().context("cannot write the telemetry CSV")?;
        self.ledger.finished(&self.path);
        Ok(())
    }
}
