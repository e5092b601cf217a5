//! The supervisor's record of a run, from the control thread's telemetry: the black box
//! of the last periods (written on every fault), the telemetry CSV, the history for
//! plots, the faults and the tracking error for the summary.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::Path;

use anyhow::{Context, Result};
use ehs_config::Config;
use ehs_ctl::WarningInfo;
use tracing::{error, info, warn};

use crate::estimate_watch::DeadTimeWatch;
use crate::plots::History;
use crate::summary::{FaultEntry, Tracking, WarningEntry};
use crate::telemetry::{CycleRecord, StateCode};

/// What the supervisor keeps of the records.
pub struct RunRecord {
    black_box: VecDeque<CycleRecord>,
    csv: Option<BufWriter<File>>,
    history: Option<History>,
    tracking: Tracking,
    running_since_s: Option<f64>,
    faults: Vec<FaultEntry>,
    watch: DeadTimeWatch,
    raised: Vec<WarningEntry>,
    divergence_peak_rad: Option<f64>,
    /// The newest record.
    pub last: CycleRecord,
}

impl RunRecord {
    /// Opens the telemetry CSV, if configured; keeps a history for plots if asked.
    pub fn new(config: &Config, keep_history: bool) -> Result<Self> {
        let csv = match config.telemetry.csv_path.as_str() {
            "" => None,
            path => Some(open_csv(Path::new(path))?),
        };
        Ok(Self {
            black_box: VecDeque::with_capacity(config.safety.black_box_cycles as usize),
            csv,
            history: keep_history.then(History::new),
            tracking: Tracking::default(),
            running_since_s: None,
            faults: Vec::new(),
            watch: DeadTimeWatch::default(),
            raised: Vec::new(),
            divergence_peak_rad: None,
            last: CycleRecord::default(),
        })
    }

    /// Takes one record: black box, history, state changes (logged; a fault writes the
    /// black box), the dead-time warnings (logged once per excursion), tracking error,
    /// CSV.
    pub fn add(&mut self, r: CycleRecord, config: &Config) -> Result<()> {
        // The last `black_box_cycles` records (a reload may change the count).
        let keep = (config.safety.black_box_cycles as usize).max(1);
        while self.black_box.len() >= keep {
            self.black_box.pop_front();
        }
        self.black_box.push_back(r);
        if let Some(h) = self.history.as_mut() {
            h.push(&r);
        }
        self.watch_dead_time(&r, config);
        if matches!(r.state, StateCode::Running | StateCode::Holding)
            && r.divergence_rad.is_finite()
        {
            let peak = self.divergence_peak_rad.unwrap_or(0.0);
            self.divergence_peak_rad = Some(peak.max(r.divergence_rad.abs()));
        }
        if r.state != self.last.state {
            match r.state {
                StateCode::Faulted | StateCode::EStopped => {
                    error!(
                        code = r.fault_code,
                        state = r.state.name(),
                        "{}",
                        fault_line(&r)
                    );
                    self.faults.push(FaultEntry {
                        t_s: r.t_s,
                        code: r.fault_code,
                        state: r.state.name().into(),
                    });
                    self.write_black_box(&r, &config.safety.black_box_dir);
                }
                s => info!(state = s.name(), "state"),
            }
            self.running_since_s = (r.state == StateCode::Running).then_some(r.t_s);
        }
        if let Some(since) = self.running_since_s
            && r.state == StateCode::Running
            && r.t_s - since >= config.reference.blend_s.max(1.0)
        {
            let e = if r.theta_true_rad.is_finite() {
                r.theta_true_rad - r.ref_rad
            } else {
                f64::NAN
            };
            self.tracking.add(e);
        }
        if let Some(csv) = self.csv.as_mut() {
            writeln!(csv, "{}", r.csv_row()).context("cannot write the telemetry CSV")?;
        }
        self.last = r;
        Ok(())
    }

    /// Logs the dead-time warnings that begin or end with `r`.
    fn watch_dead_time(&mut self, r: &CycleRecord, config: &Config) {
        let (nominal, band) = (config.plant.dead_time_s, config.safety.dead_time_band_s);
        for c in self.watch.update(r, nominal, band) {
            let code = c.warning.code();
            if c.began {
                let message = self.watch.message(c.warning, c.estimate_s);
                warn!(code, "W{code} {}: {message}", c.warning.name());
                self.raised.push(WarningEntry {
                    t_s: r.t_s,
                    code,
                    kind: c.warning.name().into(),
                    message,
                });
            } else {
                info!(
                    code,
                    "W{code} {} cleared: dead-time estimate {:.3} s",
                    c.warning.name(),
                    c.estimate_s
                );
            }
        }
    }

    /// The warnings in force.
    pub fn warnings(&self) -> Vec<WarningInfo> {
        self.watch.warnings()
    }

    /// The warnings raised so far, each excursion once.
    pub fn raised(&self) -> &[WarningEntry] {
        &self.raised
    }

    /// The largest |divergence| while driving so far, deg.
    pub fn divergence_peak_deg(&self) -> Option<f64> {
        self.divergence_peak_rad.map(f64::to_degrees)
    }

    fn write_black_box(&self, trigger: &CycleRecord, dir: &str) {
        let dir = Path::new(dir);
        let path = dir.join(format!(
            "blackbox-{:.3}-E{}.csv",
            trigger.t_s, trigger.fault_code
        ));
        let result = std::fs::create_dir_all(dir).and_then(|()| {
            let mut w = BufWriter::new(File::create(&path)?);
            writeln!(w, "{}", CycleRecord::CSV_HEADER)?;
            for r in &self.black_box {
                writeln!(w, "{}", r.csv_row())?;
            }
            w.flush()
        });
        match result {
            Ok(()) => info!(path = %path.display(), "black box written"),
            Err(e) => error!(path = %path.display(), "cannot write the black box: {e}"),
        }
    }

    /// Writes what the CSV buffers.
    pub fn flush(&mut self) -> Result<()> {
        if let Some(csv) = self.csv.as_mut() {
            csv.flush().context("cannot write the telemetry CSV")?;
        }
        Ok(())
    }

    /// The run's history, if kept.
    pub fn history(&self) -> Option<&History> {
        self.history.as_ref()
    }

    /// The tracking error so far.
    pub(crate) fn tracking(&self) -> &Tracking {
        &self.tracking
    }

    /// The faults latched so far.
    pub fn faults(&self) -> &[FaultEntry] {
        &self.faults
    }
}

/// `E204 <reason> [value 1.51]: supply pressure 1.510 of the model's`: code, reason,
/// the value that tripped it, and for an implausible estimate which one.
fn fault_line(r: &CycleRecord) -> String {
    let kind = ehs_safety::FaultKind::ALL
        .iter()
        .find(|k| k.code() == r.fault_code);
    let mut line = format!(
        "E{} {}",
        r.fault_code,
        kind.map_or("unknown fault", |k| k.reason())
    );
    if r.fault_value.is_finite() {
        line.push_str(&format!(" [value {:.6}]", r.fault_value));
    }
    if kind == Some(&ehs_safety::FaultKind::EstimateImplausible)
        && let Some(i) = r.estimates.implausible()
    {
        line.push_str(&format!(": {i}"));
    }
    line
}

fn open_csv(path: &Path) -> Result<BufWriter<File>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(file);
    writeln!(w, "{}", CycleRecord::CSV_HEADER)?;
    Ok(w)
}
