//! Where the supervisor's drain of the telemetry ring sends each period's record: a fan-out
//! over [`Sink`]s (the black box, the telemetry CSV, the plots). A sink that fails is
//! logged once, stopped and reported ([`SinkFailure`]); the others and the control go on.
//!
//! A new sink is one file here implementing [`Sink`] and one line in [`Sinks::open`].

use std::path::Path;

use anyhow::Result;
use ehs_config::Config;
use serde::Serialize;
use tracing::error;

use crate::telemetry::CycleRecord;

mod black_box;
mod csv;
mod plots;
mod row;

pub use plots::History;

/// Something that takes every period's record, off the control thread.
pub trait Sink {
    /// What it is, for logs and the summary, e.g. `telemetry CSV`.
    fn name(&self) -> &'static str;
    /// Takes one record (`config`: the configuration in force, reloads included).
    fn take(&mut self, record: &CycleRecord, config: &Config) -> Result<()>;
    /// Writes what it still holds, at the end of the run.
    fn finish(&mut self) -> Result<()>;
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
    last_t_s: f64,
}

impl Sinks {
    /// The configured sinks: the black box (`[safety] black_box_dir`, checked writable
    /// here), the telemetry CSV (`[telemetry] csv_path`, if set), the plots (`plots`).
    pub fn open(config: &Config, plots: Option<&Path>) -> Result<Self> {
        let mut live: Vec<Box<dyn Sink>> = Vec::new();
        live.push(Box::new(black_box::BlackBox::open(config)?));
        if let Some(csv) = csv::TelemetryCsv::open(config)? {
            live.push(Box::new(csv));
        }
        if let Some(dir) = plots {
            live.push(Box::new(plots::Plots::new(dir)));
        }
        Ok(Self::with(live))
    }

    /// A fan-out over `live`.
    pub fn with(live: Vec<Box<dyn Sink>>) -> Self {
        Self {
            live,
            failures: Vec::new(),
            last_t_s: 0.0,
        }
    }

    /// Gives `record` to every sink still working; one that fails is stopped.
    pub fn take(&mut self, record: &CycleRecord, config: &Config) {
        self.last_t_s = record.t_s;
        for f in &mut self.failures {
            f.records_lost += 1;
        }
        let failures = &mut self.failures;
        self.live
            .retain_mut(|sink| match sink.take(record, config) {
                Ok(()) => true,
                Err(e) => {
                    failures.push(failed(sink.as_ref(), record.t_s, &e));
                    false
                }
            });
    }

    /// Finishes every sink still working (at the end of the run).
    pub fn finish(&mut self) {
        for mut sink in std::mem::take(&mut self.live) {
            if let Err(e) = sink.finish() {
                self.failures.push(failed(sink.as_ref(), self.last_t_s, &e));
            }
        }
    }

    /// The sinks that failed, in order.
    pub fn failures(&self) -> &[SinkFailure] {
        &self.failures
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
