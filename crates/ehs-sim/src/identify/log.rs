//! Reading a rig's log: ehs-sim's per-run CSV or ehsd's telemetry CSV, into contiguous
//! segments of equally spaced control periods. Only what a rig records is read: the
//! time, the current applied over the period, and the measured (delayed) angle and load
//! pressure; never the true state.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::bounds::{self, Bounds};
use super::joints::Joints;

/// Largest log read, bytes (about half an hour of ehsd telemetry at 1 kHz).
pub const MAX_LOG_BYTES: u64 = 256 << 20;
/// Largest number of data rows read (16.7 min at 1 kHz; an identification run needs
/// tens of seconds).
pub const MAX_LOG_ROWS: usize = 1_000_000;
/// A time step longer than this many periods starts a new segment (a gap in the log).
const GAP_PERIODS: f64 = 1.5;
/// A time step shorter than this many periods is refused (duplicated or corrupt rows).
const MIN_STEP_PERIODS: f64 = 0.5;

/// Which program wrote the log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogFormat {
    /// `ehs-sim compare --out DIR`: `DIR/<controller>_<trajectory>_d<delay>.csv`.
    Sim,
    /// ehsd's telemetry CSV (the rows of `crates/ehsd/src/supervisor/sinks/row.rs`).
    Telemetry,
}

impl LogFormat {
    /// A short name for the report.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sim => "ehs-sim per-run CSV",
            Self::Telemetry => "ehsd telemetry CSV",
        }
    }
}

/// Contiguous, equally spaced control periods of a log.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Segment {
    /// Line of the segment's first row in the file (1-based, the header is line 1).
    pub first_line: u64,
    /// Time of each period, s.
    pub t_s: Vec<f64>,
    /// Current applied over each period (from its time to the next), A.
    pub current_a: Vec<f64>,
    /// Angle measured at each period (the plant's angle one dead time earlier), rad.
    pub theta_rad: Vec<f64>,
    /// Load pressure measured at each period (as the angle), Pa.
    pub pl_pa: Vec<f64>,
}

impl Segment {
    /// Number of periods.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True without periods.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    fn push(&mut self, row: &Row) {
        if self.is_empty() {
            self.first_line = row.line;
        }
        self.t_s.push(row.t_s);
        self.current_a.push(row.current_a);
        self.theta_rad.push(row.theta_rad);
        self.pl_pa.push(row.pl_pa);
    }
}

/// A log split into segments.
#[derive(Clone, Debug, PartialEq)]
pub struct Log {
    /// The file.
    pub path: PathBuf,
    /// Its format.
    pub format: LogFormat,
    /// Control period (median time step), s.
    pub period_s: f64,
    /// The usable segments, in file order.
    pub segments: Vec<Segment>,
    /// Data rows in the file.
    pub rows: usize,
    /// Rows skipped: joint not driven, or no measurement (ehsd telemetry only).
    pub skipped_rows: usize,
}

impl Log {
    /// Periods in all segments.
    pub fn samples(&self) -> usize {
        self.segments.iter().map(Segment::len).sum()
    }
}

/// One data row as read.
#[derive(Clone, Copy, Debug)]
struct Row {
    line: u64,
    t_s: f64,
    current_a: f64,
    theta_rad: f64,
    pl_pa: f64,
}

/// Column positions of the values read.
struct Columns {
    format: LogFormat,
    t_s: usize,
    current_a: usize,
    theta_rad: usize,
    pl_pa: usize,
    state: Option<usize>,
    /// ehsd's `joint` column (the row's joint's name).
    joint: Option<usize>,
}

/// Telemetry states in which the joint is driven in closed loop.
const DRIVEN_STATES: [&str; 2] = ["running", "holding"];

fn columns(path: &Path, header: &csv::StringRecord) -> Result<Columns> {
    let find = |name: &str| header.iter().position(|h| h == name);
    let format = if find("cycle").is_some() && find("state").is_some() {
        LogFormat::Telemetry
    } else {
        LogFormat::Sim
    };
    let need = |name: &str| {
        find(name).with_context(|| {
            let why = if name == "pl_pa" {
                " (identification needs the measured load pressure)"
            } else {
                ""
            };
            format!(
                "{}:1: missing column '{name}'{why} ({}: needs t_s, current_a, theta_meas_rad, \
                 pl_pa)",
                path.display(),
                format.name()
            )
        })
    };
    Ok(Columns {
        format,
        t_s: need("t_s")?,
        current_a: need("current_a")?,
        theta_rad: need("theta_meas_rad")?,
        pl_pa: need("pl_pa")?,
        state: find("state"),
        joint: find("joint"),
    })
}

/// Where a field is: the file, its line and the bounds of its column.
struct At<'a> {
    path: &'a Path,
    line: u64,
    bounds: &'a Bounds,
}

/// Parses one field: a number, NaN allowed only where `nan_ok`.
fn number(at: &At, name: &str, text: &str, nan_ok: bool) -> Result<f64> {
    let (path, line) = (at.path.display(), at.line);
    let v: f64 = text
        .trim()
        .parse()
        .with_context(|| format!("{path}:{line}: {name} '{text}' is not a number"))?;
    if v.is_infinite() || (v.is_nan() && !nan_ok) {
        bail!("{path}:{line}: {name} must be finite, got {text}");
    }
    Ok(v)
}

/// Refuses a value of column `name` beyond its bound.
fn bounded(at: &At, name: &str, v: f64) -> Result<f64> {
    match at.bounds.refuse(name, v) {
        Some(why) => bail!("{}:{}: {why}", at.path.display(), at.line),
        None => Ok(v),
    }
}

/// The time of `record` (within its bound), and its row unless the telemetry says the
/// joint was not driven or had no measurement; a row used has every value within its
/// bound (a skipped row's are not used).
fn row(at: &At, cols: &Columns, record: &csv::StringRecord) -> Result<(f64, Option<Row>)> {
    let field = |i: usize, name: &str| {
        record.get(i).with_context(|| {
            format!(
                "{}:{}: {} fields, no column '{name}'",
                at.path.display(),
                at.line,
                record.len()
            )
        })
    };
    let telemetry = cols.format == LogFormat::Telemetry;
    let value = |i: usize, name: &str| number(at, name, field(i, name)?, telemetry);
    let t_s = bounded(
        at,
        "t_s",
        number(at, "t_s", field(cols.t_s, "t_s")?, false)?,
    )?;
    let driven = match cols.state {
        Some(i) if telemetry => DRIVEN_STATES.contains(&field(i, "state")?.trim()),
        _ => true,
    };
    let r = Row {
        line: at.line,
        t_s,
        current_a: value(cols.current_a, "current_a")?,
        theta_rad: value(cols.theta_rad, "theta_meas_rad")?,
        pl_pa: value(cols.pl_pa, "pl_pa")?,
    };
    let measured = r.current_a.is_finite() && r.theta_rad.is_finite() && r.pl_pa.is_finite();
    if !(driven && measured) {
        return Ok((t_s, None));
    }
    bounded(at, "current_a", r.current_a)?;
    bounded(at, "theta_meas_rad", r.theta_rad)?;
    bounded(at, "pl_pa", r.pl_pa)?;
    Ok((t_s, Some(r)))
}

/// Reads `path`: every row checked (numbers, finite, time within `bounds` and
/// increasing), ehsd rows kept only where the joint was driven (`running`, `holding`) and
/// measured (no NaN); every value kept within `bounds`; the kept rows split into segments
/// at gaps. Of a telemetry CSV of several joints (its `joint` column), only the rows of
/// `joint` are read; without `joint` such a log is refused, naming its joints. Errors
/// name the file, the line and the reason.
pub fn read(path: &Path, bounds: &Bounds, joint: Option<&str>) -> Result<Log> {
    let bytes = read_bytes(path)?;
    let mut lines = Lines::new(&bytes);
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let header = reader
        .headers()
        .with_context(|| format!("{}:1: cannot read the header", path.display()))?
        .clone();
    let cols = columns(path, &header)?;
    let mut kept: Vec<Option<Row>> = Vec::new();
    let mut last_t: Option<f64> = None;
    let mut record = csv::StringRecord::new();
    let mut last_line = 1;
    let mut joints = Joints::default();
    loop {
        let more = reader.read_record(&mut record).map_err(|e| {
            let byte = e
                .position()
                .map_or(reader.position().byte(), csv::Position::byte);
            let line = lines.at(byte);
            anyhow::anyhow!(
                "{}:{line}: malformed row: {}",
                path.display(),
                malformed(&e)
            )
        })?;
        if !more {
            break;
        }
        let line = lines.at(record.position().map_or(0, csv::Position::byte));
        last_line = line;
        if kept.len() >= MAX_LOG_ROWS {
            bail!(
                "{}:{line}: more than {MAX_LOG_ROWS} rows (split the log)",
                path.display()
            );
        }
        if let Some(i) = cols.joint {
            let name = record.get(i).unwrap_or("").trim();
            if !joints.take(path, line, name, joint)? {
                continue;
            }
        }
        let at = At { path, line, bounds };
        let (t, r) = row(&at, &cols, &record)?;
        if let Some(prev) = last_t
            && t <= prev
        {
            bail!(
                "{}:{line}: t_s not increasing ({t} s after {prev} s)",
                path.display()
            );
        }
        last_t = Some(t);
        kept.push(r);
    }
    joints.finish(path, joint)?;
    segment(path, cols.format, bounds, &kept, last_line)
}

/// What is wrong with a row the csv crate refuses (without its own line count).
fn malformed(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields, the rows before have {expected_len}"),
        csv::ErrorKind::Utf8 { err, .. } => format!("not UTF-8 ({err})"),
        _ => e.to_string(),
    }
}

/// The file's bytes: a regular file (a FIFO or a device is refused without blocking) of
/// at most [`MAX_LOG_BYTES`].
fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read as _;
    let cannot = || format!("cannot read {}", path.display());
    let meta = std::fs::metadata(path).with_context(cannot)?;
    if !meta.is_file() {
        bail!("{}: not a regular file", path.display());
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .with_context(cannot)?
        .take(MAX_LOG_BYTES + 1)
        .read_to_end(&mut bytes)
        .with_context(cannot)?;
    if bytes.len() as u64 > MAX_LOG_BYTES {
        bail!(
            "{}: more than the {MAX_LOG_BYTES} bytes read (split the log)",
            path.display()
        );
    }
    Ok(bytes)
}

/// Line numbers as an editor counts them (1-based, a line ends at `\n`) of byte
/// positions, asked for in increasing order (the csv crate's own count is one short per
/// line on a file with `\r\n` endings, as Python's csv module writes them).
struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: u64,
}

impl<'a> Lines<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self {
            bytes,
            pos: 0,
            line: 1,
        }
    }

    /// The line of the record the csv crate places at `byte` (not before the last one
    /// asked for): it places a record where the one before ended, before its line end
    /// and the empty lines it skips, so the record starts at the first byte on that is
    /// no line end.
    fn at(&mut self, byte: u64) -> u64 {
        let mut end = usize::try_from(byte)
            .unwrap_or(usize::MAX)
            .clamp(self.pos, self.bytes.len());
        while matches!(self.bytes.get(end), Some(b'\r' | b'\n')) {
            end += 1;
        }
        let newlines = self.bytes[self.pos..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        self.line += newlines as u64;
        self.pos = end;
        self.line
    }
}

/// The period: the median step between consecutive kept rows, to the nanosecond
/// (decimal times are not exact in binary), within [`bounds::MIN_PERIOD_S`] ..=
/// [`bounds::MAX_PERIOD_S`]. A refusal names the first row whose step is on the wrong
/// side, or the file's last line if no two consecutive rows are usable.
fn period(path: &Path, format: LogFormat, rows: &[Option<Row>], last_line: u64) -> Result<f64> {
    let pairs = || {
        rows.windows(2).filter_map(|w| match (w[0], w[1]) {
            (Some(a), Some(b)) => Some((b.line, b.t_s - a.t_s)),
            _ => None,
        })
    };
    let mut steps: Vec<f64> = pairs().map(|(_, dt)| dt).collect();
    if steps.is_empty() {
        bail!(
            "{}:{last_line}: no two consecutive usable rows up to the end ({} rows{})",
            path.display(),
            rows.len(),
            if format == LogFormat::Telemetry {
                "; only rows in state running or holding with a measurement are used"
            } else {
                ""
            }
        );
    }
    steps.sort_by(f64::total_cmp);
    let period_s = (steps[steps.len() / 2] * 1e9).round() * 1e-9;
    let (min, max) = (bounds::MIN_PERIOD_S, bounds::MAX_PERIOD_S);
    if !(min..=max).contains(&period_s) {
        let short = period_s < min;
        let (line, dt) = pairs()
            .find(|&(_, dt)| if short { dt < min } else { dt > max })
            .unwrap_or((last_line, period_s));
        bail!(
            "{}:{line}: time step {dt:e} s: the log's period (its median time step) is \
             {period_s:e} s, outside the {min:e} .. {max:e} s read",
            path.display()
        );
    }
    Ok(period_s)
}

/// Splits the kept rows (None: skipped) into segments at skipped rows and time gaps;
/// within a segment a step shorter than half the period or faster than `bounds` allow is
/// refused.
fn segment(
    path: &Path,
    format: LogFormat,
    bounds: &Bounds,
    rows: &[Option<Row>],
    last_line: u64,
) -> Result<Log> {
    let period_s = period(path, format, rows, last_line)?;
    let mut segments = vec![Segment::default()];
    let mut prev: Option<Row> = None;
    for r in rows {
        let Some(r) = *r else {
            prev = None;
            segments.push(Segment::default());
            continue;
        };
        if let Some(p) = prev {
            let dt = r.t_s - p.t_s;
            if dt < MIN_STEP_PERIODS * period_s {
                bail!(
                    "{}:{}: time step {dt} s is less than half the period {period_s} s",
                    path.display(),
                    r.line
                );
            }
            if dt > GAP_PERIODS * period_s {
                segments.push(Segment::default());
            } else if let Some(why) = bounds.refuse_speed(p.theta_rad, r.theta_rad, dt) {
                bail!("{}:{}: {why}", path.display(), r.line);
            }
        }
        if let Some(s) = segments.last_mut() {
            s.push(&r);
        }
        prev = Some(r);
    }
    segments.retain(|s| s.len() >= 2);
    Ok(Log {
        path: path.to_owned(),
        format,
        period_s,
        segments,
        rows: rows.len(),
        skipped_rows: rows.iter().filter(|r| r.is_none()).count(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log_of(text: &str) -> Result<Log> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        std::fs::write(&path, text).unwrap();
        read(&path, &Bounds::of(&ehs_config::Config::default()), None)
    }

    #[test]
    fn reads_the_sim_columns_and_ignores_the_truth() {
        let mut text = String::from("t_s,theta_true_rad,theta_meas_rad,current_a,pl_pa\n");
        for k in 0..5 {
            text += &format!("{},{},0.1,0.001,2e5\n", f64::from(k) * 1e-3, 9.0);
        }
        let log = log_of(&text).unwrap();
        assert_eq!(log.format, LogFormat::Sim);
        assert_eq!(log.segments.len(), 1);
        assert_eq!(log.segments[0].theta_rad, vec![0.1; 5]);
        assert!((log.period_s - 1e-3).abs() < 1e-12);
    }

    #[test]
    fn telemetry_keeps_driven_measured_rows_in_segments() {
        let mut text = String::from("cycle,t_s,state,theta_meas_rad,current_a,pl_pa\n");
        for k in 0..12 {
            let state = if k == 5 { "faulted" } else { "running" };
            let theta = if k == 9 { "NaN" } else { "0.2" };
            text += &format!("{k},{},{state},{theta},0.0,1e5\n", f64::from(k) * 1e-3);
        }
        let log = log_of(&text).unwrap();
        assert_eq!(log.format, LogFormat::Telemetry);
        let lens: Vec<usize> = log.segments.iter().map(Segment::len).collect();
        assert_eq!(lens, vec![5, 3, 2]);
        assert_eq!(log.skipped_rows, 2);
        assert_eq!(log.segments[1].first_line, 8);
    }

    #[test]
    fn a_log_of_several_joints_is_read_one_joint_at_a_time() {
        let mut text = String::from("cycle,t_s,state,theta_meas_rad,current_a,pl_pa,joint\n");
        for k in 0..6 {
            let t = f64::from(k) * 1e-3;
            text += &format!("{k},{t},running,0.1,0.001,1e5,left\n");
            text += &format!("{k},{t},running,-0.3,0.002,1e5,right\n");
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        std::fs::write(&path, &text).unwrap();
        let bounds = Bounds::of(&ehs_config::Config::default());
        let right = read(&path, &bounds, Some("right")).unwrap();
        assert_eq!(right.segments[0].theta_rad, vec![-0.3; 6]);
        let e = read(&path, &bounds, None).unwrap_err().to_string();
        assert!(
            e.ends_with("log.csv:4: rows of several joints (left, right): give --joint NAME"),
            "{e}"
        );
        let e = read(&path, &bounds, Some("knee")).unwrap_err().to_string();
        assert!(
            e.ends_with("no row of joint 'knee' (its joints: left, right)"),
            "{e}"
        );
    }

    #[test]
    fn bad_input_names_file_line_and_reason() {
        let e = log_of("t_s,current_a,theta_meas_rad\n0,0,0\n").unwrap_err();
        assert!(e.to_string().contains(":1: missing column 'pl_pa'"), "{e}");
        let e = log_of("t_s,current_a,theta_meas_rad,pl_pa\n0,0,0,0\n0.001,0,x,0\n").unwrap_err();
        assert!(
            e.to_string()
                .contains(":3: theta_meas_rad 'x' is not a number"),
            "{e}"
        );
        let e = log_of("t_s,current_a,theta_meas_rad,pl_pa\n0,0,0,0\n0.001,NaN,0,0\n").unwrap_err();
        assert!(
            e.to_string().contains(":3: current_a must be finite"),
            "{e}"
        );
        let e =
            log_of("t_s,current_a,theta_meas_rad,pl_pa\n0.002,0,0,0\n0.001,0,0,0\n").unwrap_err();
        assert!(e.to_string().contains(":3: t_s not increasing"), "{e}");
        let e = log_of("t_s,current_a,theta_meas_rad,pl_pa\n").unwrap_err();
        assert!(
            e.to_string().contains("no two consecutive usable rows"),
            "{e}"
        );
    }

    #[test]
    fn lines_are_counted_as_an_editor_does_with_either_line_end() {
        for end in ["\n", "\r\n"] {
            let head = "t_s,current_a,theta_meas_rad,pl_pa";
            let text = [head, "0,0,0,0", "", "0.001,0,0,0", "0.002,0,0,1e150", ""].join(end);
            let e = log_of(&text).unwrap_err().to_string();
            assert!(
                e.contains(":5: pl_pa 1e150 Pa is beyond 1e8 Pa"),
                "{end:?}: {e}"
            );
            let text = [head, "0,0,0,0", "", "0.001,0,0", ""].join(end);
            let e = log_of(&text).unwrap_err().to_string();
            assert!(
                e.contains(":4: malformed row: 3 fields, the rows before have 4"),
                "{end:?}: {e}"
            );
        }
    }
}
