//! Where the supervisor's drain of the telemetry ring sends each period's record: a fan-out
//! over [`Sink`]s (the black box, the telemetry CSV, the plots, the MCAP recording, the
//! live UDP stream, the disk cap). A sink that fails is logged once, stopped and reported
//! ([`SinkFailure`]); the others and the control go on.
//!
//! A new sink is one file here implementing [`Sink`] and one line in [`Sinks::open`].

use std::collections::BTreeMap;
use std::path::Path;
use std::time::SystemTime;

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_retention::RunPath;
use ehs_telemetry::LatencyStats;
use serde::Serialize;
use tracing::error;

use ehs_loop::telemetry::CycleRecord;

mod black_box;
mod csv;
mod disk_cap;
mod plots;
mod recording;
mod row;
mod stream;

pub use plots::History;

/// Something that takes every period's record, off the control thread.
pub trait Sink {
    /// What it is, for logs and the summary, e.g. `telemetry CSV`.
    fn name(&self) -> &'static str;
    /// Takes one record (`config`: the configuration in force, reloads included).
    fn take(&mut self, record: &CycleRecord, config: &Config) -> Result<()>;
    /// Takes what the supervisor did that the records do not show (most sinks ignore it).
    fn note(&mut self, note: &Note<'_>) -> Result<()> {
        let _ = note;
        Ok(())
    }
    /// Writes what it still holds, at the end of the run.
    fn finish(&mut self) -> Result<()>;
    /// What it did, for the summary's `sinks` (e.g. the stream's counters).
    fn report(&self) -> Option<serde_json::Value> {
        None
    }
}

/// Something the supervisor did that the records do not show.
#[derive(Debug)]
pub enum Note<'a> {
    /// An operator command accepted or refused: the line that says which.
    Command(&'a str),
    /// The configuration file reloaded (its content as read), or the reload refused
    /// (why).
    Reload(Result<&'a [u8], &'a str>),
    /// Another sink failed and was stopped.
    SinkFailed(&'a SinkFailure),
    /// The run's timing, at its end (before [`Sink::finish`]).
    End(&'a LatencyStats),
}

/// Where the run's files go, besides the configuration's: the command line's.
#[derive(Clone, Copy, Debug)]
pub struct Outputs<'a> {
    /// The configuration file (recorded as read).
    pub config_path: &'a Path,
    /// `--plots DIR`.
    pub plots: Option<&'a Path>,
    /// `--mcap FILE` (instead of `[telemetry] mcap_path`).
    pub mcap: Option<&'a Path>,
}

/// A sink that failed and was stopped.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SinkFailure {
    /// Which sink.
    pub sink: &'static str,
    /// Time of the record it failed on (telemetry `t_s`), s.
    pub t_s: f64,
    /// Why, in one line.
    pub error: String,
    /// Records it did not take after it failed.
    pub records_lost: u64,
}

/// The sinks of a run, and those that failed.
pub struct Sinks {
    live: Vec<Box<dyn Sink>>,
    failures: Vec<SinkFailure>,
    reports: BTreeMap<&'static str, serde_json::Value>,
    last_t_s: f64,
}

/// The names of `config`'s joints, in order (the rows' `joint` column).
pub(crate) fn joint_names(config: &Config) -> Vec<String> {
    config.joints().iter().map(|j| j.name.clone()).collect()
}

impl Sinks {
    /// The configured sinks: the disk cap (`[telemetry] disk_cap_mb`, swept here first),
    /// the black box (`[safety] black_box_dir`, checked writable here), the telemetry CSV
    /// (`[telemetry] csv_path`), the MCAP recording (`outputs.mcap` or `[telemetry]
    /// mcap_path`), the live stream (`[telemetry] stream_udp`), the plots
    /// (`outputs.plots`); each only if configured.
    pub fn open(config: &Config, outputs: Outputs<'_>) -> Result<Self> {
        let t = &config.telemetry;
        let mcap = match (outputs.mcap, t.mcap_path.as_str()) {
            (Some(path), _) => Some(RunPath::new(path).context("--mcap")?),
            (None, "") => None,
            (None, path) => Some(RunPath::new(path).context("[telemetry] mcap_path")?),
        };
        let mcap_file = mcap.as_ref().map(|m| m.at(SystemTime::now()));
        let ledger = disk_cap::Ledger::new(config);
        let mut live: Vec<Box<dyn Sink>> = Vec::new();
        if let Some(cap) = disk_cap::DiskCap::open(config, &ledger)? {
            live.push(Box::new(cap));
        }
        live.push(Box::new(black_box::BlackBox::open(config, ledger.clone())?));
        if let Some(csv) = csv::TelemetryCsv::open(config, ledger.clone())? {
            live.push(Box::new(csv));
        }
        if let Some(path) = &mcap_file {
            live.push(Box::new(recording::Recording::open(
                path,
                outputs.config_path,
                config,
                ledger,
            )?));
        }
        if !t.stream_udp.is_empty() {
            live.push(Box::new(stream::LiveStream::open(config)?));
        }
        if let Some(dir) = outputs.plots {
            live.push(Box::new(plots::Plots::new(dir, joint_names(config))));
        }
        Ok(Self::with(live))
    }

    /// A fan-out over `live`.
    pub fn with(live: Vec<Box<dyn Sink>>) -> Self {
        Self {
            live,
            failures: Vec::new(),
            reports: BTreeMap::new(),
            last_t_s: 0.0,
        }
    }

    /// Gives `record` to every sink still working; one that fails is stopped.
    pub fn take(&mut self, record: &CycleRecord, config: &Config) {
        self.last_t_s = record.t_s;
        for f in &mut self.failures {
            f.records_lost += 1;
        }
        let failed_before = self.failures.len();
        let failures = &mut self.failures;
        self.live
            .retain_mut(|sink| match sink.take(record, config) {
                Ok(()) => true,
                Err(e) => {
                    failures.push(failed(sink.as_ref(), record.t_s, &e));
                    false
                }
            });
        self.tell_failures(failed_before);
    }

    /// Gives `note` to every sink still working; one that fails is stopped.
    pub fn note(&mut self, note: &Note<'_>) {
        let failed_before = self.failures.len();
        let (failures, t_s) = (&mut self.failures, self.last_t_s);
        self.live.retain_mut(|sink| match sink.note(note) {
            Ok(()) => true,
            Err(e) => {
                failures.push(failed(sink.as_ref(), t_s, &e));
                false
            }
        });
        self.tell_failures(failed_before);
    }

    /// Tells the sinks still working of the failures from `from` on.
    fn tell_failures(&mut self, from: usize) {
        // A failure while telling is told by the nested call.
        for i in from..self.failures.len() {
            let failure = self.failures[i].clone();
            self.note(&Note::SinkFailed(&failure));
        }
    }

    /// Finishes every sink still working (at the end of the run) and keeps their reports.
    pub fn finish(&mut self) {
        for mut sink in std::mem::take(&mut self.live) {
            if let Err(e) = sink.finish() {
                self.failures.push(failed(sink.as_ref(), self.last_t_s, &e));
            }
            if let Some(report) = sink.report() {
                self.reports.insert(sink.name(), report);
            }
        }
    }

    /// The sinks that failed, in order.
    pub fn failures(&self) -> &[SinkFailure] {
        &self.failures
    }

    /// What the finished sinks reported, by name.
    pub fn reports(&self) -> &BTreeMap<&'static str, serde_json::Value> {
        &self.reports
    }
}

/// Logs a sink's failure, once.
fn failed(sink: &dyn Sink, t_s: f64, e: &anyhow::Error) -> SinkFailure {
    let failure = SinkFailure {
        sink: sink.name(),
        t_s,
        error: format!("{e:#}"),
        records_lost: 0,
    };
    error!(
        sink = failure.sink,
        "{} failed at t = {:.3} s and is stopped (control goes on): {}",
        failure.sink,
        t_s,
        failure.error
    );
    failure
}

#[cfg(test)]
mod tests;
