//! The telemetry CSV (`[telemetry] csv_path`): every period, one row.

use std::fs::File;
use std::path::Path;

use anyhow::{Context, Result};
use ehs_config::Config;

use super::Sink;
use super::row::{Row, writer};
use crate::telemetry::CycleRecord;

/// The telemetry CSV being written.
pub struct TelemetryCsv {
    csv: csv::Writer<File>,
}

impl TelemetryCsv {
    /// Creates the configured file (and its directory); `None` when none is configured.
    pub fn open(config: &Config) -> Result<Option<Self>> {
        let path = match config.telemetry.csv_path.as_str() {
            "" => return Ok(None),
            path => Path::new(path),
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Some(Self { csv: writer(file) }))
    }
}

impl Sink for TelemetryCsv {
    fn name(&self) -> &'static str {
        "telemetry CSV"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        self.csv
            .serialize(Row::from(record))
            .context("cannot write the telemetry CSV")
    }

    fn finish(&mut self) -> Result<()> {
        self.csv.flush().context("cannot write the telemetry CSV")
    }
}
