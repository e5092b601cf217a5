//! The MCAP recording (`--mcap FILE` or `[telemetry] mcap_path`): every period on
//! `/telemetry`, the state changes, faults, operator commands, reloads and sink failures
//! on `/events`, the latency statistics on `/latency` at the end; the configuration file
//! attached as read at the start and after every reload (`ehs-mcap`). With several
//! joints each joint's periods go on `/joint/NAME/telemetry` (and `/telemetry` stays
//! empty), its events on the common `/events` with the joint's name first.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_mcap::{Channel, Options, Recorder, RunChannels, config_record, log_time_ns, run_metadata};
use ehs_telemetry::{Event, EventKind, Telemetry};
use serde::Serialize;

use super::disk_cap::Ledger;
use super::{Note, Sink};
use crate::supervisor::run_record::fault_line;
use ehs_loop::joints::MAX_JOINTS;
use ehs_loop::telemetry::{CycleRecord, StateCode};

/// The recording being written.
pub struct Recording {
    path: PathBuf,
    config_path: String,
    recorder: Option<Recorder<BufWriter<File>>>,
    channels: RunChannels,
    /// The joints' names, in configuration order.
    names: Vec<String>,
    /// With several joints, each joint's name and telemetry channel; empty for one.
    joints: Vec<(String, Channel<Telemetry>)>,
    /// Each joint's newest state and fault code, for its events.
    states: [Option<(StateCode, u16)>; MAX_JOINTS],
    last: Option<CycleRecord>,
    messages: u64,
    ledger: Ledger,
}

impl Recording {
    /// Creates the file at `path` (its directory exists: `supervisor::dirs`), listed in
    /// `ledger`: the run's metadata, the configuration file at `config_path` as read, the
    /// channels.
    pub fn open(path: &Path, config_path: &Path, config: &Config, ledger: Ledger) -> Result<Self> {
        let context = || format!("MCAP recording {}", path.display());
        let mut r = Recorder::create(path, Options::default()).with_context(context)?;
        ledger.writing(path);
        let content = std::fs::read(config_path)
            .with_context(|| format!("cannot read {}", config_path.display()))?;
        let config_name = config_path.display().to_string();
        let extra = [
            ("config_path".to_owned(), config_name.clone()),
            ("config_sha256".to_owned(), ehs_mcap::sha256_hex(&content)),
            (
                "backend".to_owned(),
                format!("{:?}", config.bus.backend).to_lowercase(),
            ),
        ];
        r.metadata(
            "run",
            run_metadata("ehsd", env!("CARGO_PKG_VERSION"), extra),
        )
        .with_context(context)?;
        config_record(&mut r, &config_name, &content, 0, "start").with_context(context)?;
        let channels = RunChannels::add(&mut r, "").with_context(context)?;
        let names = super::joint_names(config);
        let mut joints = Vec::new();
        if names.len() > 1 {
            for name in names.clone() {
                let channel = r
                    .channel(&format!("/joint/{name}/telemetry"))
                    .with_context(context)?;
                joints.push((name, channel));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            config_path: config_name,
            recorder: Some(r),
            channels,
            names,
            joints,
            states: [None; MAX_JOINTS],
            last: None,
            messages: 0,
            ledger,
        })
    }

    /// The newest record's time, s (0 before the first).
    fn t_s(&self) -> f64 {
        self.last.map_or(0.0, |l| l.t_s)
    }

    /// Writes an event of `kind` at the newest record's time and state.
    fn event(&mut self, kind: EventKind, text: String) -> Result<()> {
        self.event_of(self.last.unwrap_or_default(), kind, text)
    }

    /// Writes an event of `kind` at `last`'s time and state.
    fn event_of(&mut self, last: CycleRecord, kind: EventKind, text: String) -> Result<()> {
        let event = Event {
            t_s: last.t_s,
            kind,
            state: last.state,
            fault_code: last.fault_code,
            text,
        };
        put(&mut self.recorder, &self.channels.events, last.t_s, &event)?;
        self.messages += 1;
        Ok(())
    }
}

/// Writes `message` on `channel` at `t_s`, unless the recording is finished.
fn put<T: Serialize>(
    recorder: &mut Option<Recorder<BufWriter<File>>>,
    channel: &Channel<T>,
    t_s: f64,
    message: &T,
) -> Result<()> {
    let r = recorder.as_mut().context("the recording is finished")?;
    Ok(r.write(channel, log_time_ns(t_s), message)?)
}

impl Sink for Recording {
    fn name(&self) -> &'static str {
        "MCAP recording"
    }

    fn take(&mut self, record: &CycleRecord, _: &Config) -> Result<()> {
        let message = record.message();
        let joint = usize::from(record.joint);
        let (name, channel) = match self.joints.get(joint) {
            Some((name, channel)) => (format!("{name}: "), channel),
            None => (String::new(), &self.channels.telemetry),
        };
        put(&mut self.recorder, channel, record.t_s, &message)?;
        self.messages += 1;
        let now = Some((record.state, record.fault_code));
        let state = &mut self.states[joint.min(MAX_JOINTS - 1)];
        let changed = *state != now;
        *state = now;
        self.last = Some(*record);
        if changed {
            if record.state.latched() {
                self.event_of(
                    *record,
                    EventKind::Fault,
                    format!("{name}{}", fault_line(record, &self.names)),
                )?;
            } else {
                let text = format!("{name}state {}", record.state);
                self.event_of(*record, EventKind::State, text)?;
            }
        }
        Ok(())
    }

    fn note(&mut self, note: &Note<'_>) -> Result<()> {
        match note {
            Note::Command(line) => self.event(EventKind::Command, (*line).into()),
            Note::Reload(Ok(content)) => {
                let t = log_time_ns(self.t_s());
                let r = self
                    .recorder
                    .as_mut()
                    .context("the recording is finished")?;
                config_record(r, &self.config_path, content, t, "reload")?;
                let text = format!("configuration reloaded from {}", self.config_path);
                self.event(EventKind::Reload, text)
            }
            Note::Reload(Err(why)) => {
                self.event(EventKind::Reload, format!("reload refused: {why}"))
            }
            Note::SinkFailed(f) => self.event(
                EventKind::Sink,
                format!("{} failed and was stopped: {}", f.sink, f.error),
            ),
            Note::End(latency) => {
                let t_s = self.t_s();
                put(&mut self.recorder, &self.channels.latency, t_s, *latency)?;
                self.messages += 1;
                Ok(())
            }
        }
    }

    fn finish(&mut self) -> Result<()> {
        if let Some(r) = self.recorder.take() {
            r.finish()
                .with_context(|| format!("MCAP recording {}", self.path.display()))?;
            self.ledger.finished(&self.path);
        }
        Ok(())
    }

    fn report(&self) -> Option<serde_json::Value> {
        Some(serde_json::json!({
            "path": self.path.display().to_string(),
            "messages": self.messages,
        }))
    }
}
