//! `ehs-sim plant`: open-loop replay of a logged valve current through the model.

use std::path::Path;

use anyhow::{Context, Result, bail};
use ehs_model::{Plant, PlantParams, PlantState};
use serde::Serialize;

/// Longest profile replayed, s (an hour).
pub const MAX_DURATION_S: f64 = 3600.0;
/// Longest gap between two samples, s (the current is held across it; a log has
/// milliseconds between rows).
pub const MAX_GAP_S: f64 = 1.0;
/// Most rows read (an hour at 1 kHz).
pub const MAX_ROWS: usize = 3_600_000;

/// A current profile: strictly increasing times (s) and currents (A).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Profile {
    /// Sample times, s.
    pub time_s: Vec<f64>,
    /// Current from each sample time to the next, A.
    pub current_a: Vec<f64>,
}

/// Reads a `time_s,current_a` CSV (header required); errors name the file and line.
pub fn read_profile(path: &Path) -> Result<Profile> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let header = reader
        .headers()
        .with_context(|| format!("{}: cannot read the header", path.display()))?;
    if header.len() != 2 || &header[0] != "time_s" || &header[1] != "current_a" {
        bail!(
            "{}:1: header must be 'time_s,current_a', got '{}'",
            path.display(),
            header.iter().collect::<Vec<_>>().join(",")
        );
    }
    let mut profile = Profile::default();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let record = record.with_context(|| format!("{}:{line}: malformed row", path.display()))?;
        if record.len() != 2 {
            bail!(
                "{}:{line}: expected 2 columns, got {}",
                path.display(),
                record.len()
            );
        }
        let num = |col: usize, name: &str| -> Result<f64> {
            let v: f64 = record[col].parse().with_context(|| {
                format!(
                    "{}:{line}: {name} '{}' is not a number",
                    path.display(),
                    &record[col]
                )
            })?;
            if !v.is_finite() {
                bail!("{}:{line}: {name} must be finite, got {v}", path.display());
            }
            Ok(v)
        };
        let (t, u) = (num(0, "time_s")?, num(1, "current_a")?);
        if let Some(&prev) = profile.time_s.last() {
            if t <= prev {
                bail!(
                    "{}:{line}: time_s not increasing ({t} after {prev})",
                    path.display()
                );
            }
            if t - prev > MAX_GAP_S {
                bail!(
                    "{}:{line}: {} s after the previous row, more than {MAX_GAP_S} s",
                    path.display(),
                    t - prev
                );
            }
        }
        if profile
            .time_s
            .first()
            .is_some_and(|&t0| t - t0 > MAX_DURATION_S)
        {
            bail!(
                "{}:{line}: the profile is longer than {MAX_DURATION_S} s",
                path.display()
            );
        }
        if profile.time_s.len() >= MAX_ROWS {
            bail!("{}:{line}: more than {MAX_ROWS} rows", path.display());
        }
        profile.time_s.push(t);
        profile.current_a.push(u);
    }
    if profile.time_s.len() < 2 {
        bail!(
            "{}: needs at least 2 rows, got {}",
            path.display(),
            profile.time_s.len()
        );
    }
    Ok(profile)
}

/// Integrates the plant (from rest at theta = 0) over `profile`, holding each current
/// until the next sample; returns the state at every sample time.
pub fn replay(params: &PlantParams, profile: &Profile) -> Vec<PlantState> {
    let mut plant = Plant::new(params);
    let mut out = Vec::with_capacity(profile.time_s.len());
    out.push(plant.state());
    for w in 0..profile.time_s.len() - 1 {
        let dt = profile.time_s[w + 1] - profile.time_s[w];
        plant.advance(profile.current_a[w], 0.0, dt);
        out.push(plant.state());
    }
    out
}

/// One replayed sample as written.
#[derive(Serialize)]
struct Row {
    time_s: f64,
    theta_rad: f64,
    omega_rad_s: f64,
    pl_pa: f64,
}

/// Reads `input`, replays it and writes `time_s,theta_rad,omega_rad_s,pl_pa` to `output`.
pub fn replay_file(params: &PlantParams, input: &Path, output: &Path) -> Result<()> {
    let profile = read_profile(input)?;
    let states = replay(params, &profile);
    let mut w = csv::Writer::from_path(output)
        .with_context(|| format!("cannot create {}", output.display()))?;
    for (&time_s, s) in profile.time_s.iter().zip(&states) {
        w.serialize(Row {
            time_s,
            theta_rad: s.theta_rad,
            omega_rad_s: s.omega_rad_s,
            pl_pa: s.pl_pa,
        })
        .with_context(|| format!("cannot write {}", output.display()))?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", output.display()))?;
    eprintln!(
        "ehs-sim: replayed {} samples ({} s) into {}",
        states.len(),
        profile.time_s.last().copied().unwrap_or(0.0) - profile.time_s[0],
        output.display()
    );
    Ok(())
}
