//! `--disturbance`: an external torque on the joint (a person pushing), as pulses
//! (`pulse:t=T,torque=NM,duration=S`, repeatable) and/or a `time_s,torque_nm` CSV
//! (linear between rows, zero outside them). Positive torque pushes towards positive
//! angles (flexion).

use std::path::Path;

use anyhow::{Context, Result, bail};

/// Longest disturbance table accepted, rows (an hour at 1 kHz).
const MAX_ROWS: usize = 3_600_000;
/// Largest |torque| accepted, N m (far beyond a person; the actuator's own maximum is
/// about 118 N m).
const MAX_TORQUE_NM: f64 = 1.0e4;

/// A rectangular torque pulse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pulse {
    /// Start, s.
    pub t_s: f64,
    /// Torque, N m.
    pub torque_nm: f64,
    /// Length, s.
    pub duration_s: f64,
}

/// The external torque over a run: the sum of its pulses and its table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Disturbance {
    pulses: Vec<Pulse>,
    /// (time s, torque N m), strictly increasing in time.
    table: Vec<(f64, f64)>,
}

impl Disturbance {
    /// Builds the disturbance from the `--disturbance` arguments, each a pulse spec or a
    /// CSV path.
    pub fn from_args(args: &[String]) -> Result<Self> {
        let mut d = Self::default();
        for a in args {
            if let Some(spec) = a.strip_prefix("pulse:") {
                d.pulses
                    .push(parse_pulse(spec).with_context(|| format!("--disturbance {a}"))?);
            } else if a.to_ascii_lowercase().ends_with(".csv") {
                if !d.table.is_empty() {
                    bail!("--disturbance: only one CSV file may be given");
                }
                d.table = read_table(Path::new(a))?;
            } else {
                bail!(
                    "--disturbance: '{a}' is neither pulse:t=T,torque=NM,duration=S nor a \
                     time_s,torque_nm CSV file"
                );
            }
        }
        Ok(d)
    }

    /// True when there is no disturbance.
    pub fn is_none(&self) -> bool {
        self.pulses.is_empty() && self.table.is_empty()
    }

    /// The torque at `t_s`, N m (positive towards positive angles).
    pub fn torque_nm(&self, t_s: f64) -> f64 {
        let pulses: f64 = self
            .pulses
            .iter()
            .filter(|p| t_s >= p.t_s && t_s < p.t_s + p.duration_s)
            .map(|p| p.torque_nm)
            .sum();
        pulses + self.table_at(t_s)
    }

    fn table_at(&self, t_s: f64) -> f64 {
        let (Some(&(first, _)), Some(&(last, last_nm))) = (self.table.first(), self.table.last())
        else {
            return 0.0;
        };
        if t_s < first || t_s > last {
            return 0.0;
        }
        if t_s == last {
            return last_nm;
        }
        // first <= t_s < last: 1 <= i < len.
        let i = self.table.partition_point(|(t, _)| *t <= t_s);
        let ((t0, v0), (t1, v1)) = (self.table[i - 1], self.table[i]);
        v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)
    }
}

fn parse_pulse(spec: &str) -> Result<Pulse> {
    let (mut t, mut torque, mut duration) = (None, None, None);
    for pair in spec.split(',') {
        let (key, value) = pair
            .split_once('=')
            .with_context(|| format!("'{pair}' is not KEY=VALUE (t, torque, duration)"))?;
        let v: f64 = value
            .trim()
            .parse()
            .with_context(|| format!("'{value}' for {key} is not a number"))?;
        if !v.is_finite() {
            bail!("{key} must be finite, got {value}");
        }
        match key.trim() {
            "t" => t = Some(v),
            "torque" => torque = Some(v),
            "duration" => duration = Some(v),
            other => bail!("unknown key '{other}' (known: t, torque, duration)"),
        }
    }
    let (Some(t_s), Some(torque_nm), Some(duration_s)) = (t, torque, duration) else {
        bail!("a pulse needs t (s), torque (N m) and duration (s)");
    };
    if t_s < 0.0 || duration_s <= 0.0 {
        bail!("t must be >= 0 s and duration > 0 s");
    }
    if torque_nm.abs() > MAX_TORQUE_NM {
        bail!("|torque| {torque_nm} N m is over {MAX_TORQUE_NM} N m");
    }
    Ok(Pulse {
        t_s,
        torque_nm,
        duration_s,
    })
}

fn read_table(path: &Path) -> Result<Vec<(f64, f64)>> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let headers = reader
        .headers()
        .with_context(|| format!("{}: no header", path.display()))?
        .clone();
    let col = |name: &str| {
        headers.iter().position(|h| h == name).with_context(|| {
            format!(
                "{}: no column '{name}' (needs time_s,torque_nm)",
                path.display()
            )
        })
    };
    let (ti, vi) = (col("time_s")?, col("torque_nm")?);
    let mut rows: Vec<(f64, f64)> = Vec::new();
    for (n, record) in reader.records().enumerate() {
        let line = n + 2;
        let record =
            record.with_context(|| format!("{}:{line}: unreadable row", path.display()))?;
        if rows.len() >= MAX_ROWS {
            bail!("{}:{line}: more than {MAX_ROWS} rows", path.display());
        }
        let num = |i: usize, what: &str| -> Result<f64> {
            let s = record.get(i).unwrap_or("");
            let v: f64 = s.parse().with_context(|| {
                format!("{}:{line}: {what} '{s}' is not a number", path.display())
            })?;
            if !v.is_finite() {
                bail!("{}:{line}: {what} must be finite, got {s}", path.display());
            }
            Ok(v)
        };
        let (t, v) = (num(ti, "time_s")?, num(vi, "torque_nm")?);
        if v.abs() > MAX_TORQUE_NM {
            bail!(
                "{}:{line}: |torque_nm| {v} is over {MAX_TORQUE_NM} N m",
                path.display()
            );
        }
        if rows.last().is_some_and(|&(last, _)| t <= last) {
            bail!("{}:{line}: time_s {t} does not increase", path.display());
        }
        rows.push((t, v));
    }
    if rows.is_empty() {
        bail!("{}: no rows", path.display());
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_add_up_inside_their_windows() {
        let d = Disturbance::from_args(&[
            "pulse:t=2,torque=20,duration=0.2".into(),
            "pulse:t=2.1,torque=-5,duration=1".into(),
        ])
        .unwrap();
        assert_eq!(d.torque_nm(1.999), 0.0);
        assert_eq!(d.torque_nm(2.0), 20.0);
        assert_eq!(d.torque_nm(2.15), 15.0);
        assert_eq!(d.torque_nm(2.5), -5.0);
        assert_eq!(d.torque_nm(3.2), 0.0);
    }

    #[test]
    fn a_table_is_linear_between_rows_and_zero_outside() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("push.csv");
        std::fs::write(&p, "time_s,torque_nm\n1,0\n2,10\n3,0\n").unwrap();
        let d = Disturbance::from_args(&[p.display().to_string()]).unwrap();
        assert_eq!(d.torque_nm(0.5), 0.0);
        assert!((d.torque_nm(1.5) - 5.0).abs() < 1e-12);
        assert_eq!(d.torque_nm(2.0), 10.0);
        assert_eq!(d.torque_nm(3.5), 0.0);
    }

    #[test]
    fn bad_specs_are_refused_with_a_reason() {
        for bad in [
            "pulse:t=2,torque=20",
            "pulse:t=2,torque=x,duration=1",
            "pulse:t=-1,torque=1,duration=1",
            "pulse:t=1,torque=1e9,duration=1",
            "pulse:t=1,force=1,duration=1",
            "push",
        ] {
            assert!(Disturbance::from_args(&[bad.into()]).is_err(), "{bad}");
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.csv");
        std::fs::write(&p, "time_s,torque_nm\n1,0\n1,10\n").unwrap();
        let e = Disturbance::from_args(&[p.display().to_string()]).unwrap_err();
        assert!(format!("{e:#}").contains(":3: time_s"), "{e:#}");
    }
}
