//! Reading `time_s,angle_rad` rows with the `csv` crate, every row checked as it is read
//! so that a bad or oversized file is refused before anything large is allocated.

use std::io::Read;

use csv::{ByteRecord, ReaderBuilder, Trim};

use crate::error::angle_within_limit;
use crate::{MAX_ANGLE_DEG, PathLimits, TrajectoryError};

/// Required header line.
const HEADER: [&str; 2] = ["time_s", "angle_rad"];
/// Fewest data rows: two give one monotone interval.
const MIN_ROWS: usize = 2;
/// Most data rows (100 Hz for 40 min, 1 kHz for 250 s): bounds the memory of the path.
pub(crate) const MAX_ROWS: usize = 250_000;
/// Largest file, bytes: bounds the reader's buffers, a single huge line included.
pub(crate) const MAX_FILE_BYTES: u64 = 32 << 20;
/// Smallest time step between rows, s; it keeps the slopes finite.
const MIN_STEP_S: f64 = 1e-6;
/// Longest field quoted back in an error message, characters.
const QUOTE_CHARS: usize = 40;

/// The samples of a file and the line each came from.
#[derive(Debug, Default)]
pub(crate) struct Rows {
    pub(crate) times_s: Vec<f64>,
    pub(crate) angles_rad: Vec<f64>,
    pub(crate) lines: Vec<u64>,
}

/// Reads all of `reader`, refusing more than [`MAX_FILE_BYTES`] (at most that is held).
pub(crate) fn read_capped(source: &str, reader: impl Read) -> Result<Vec<u8>, TrajectoryError> {
    let mut data = Vec::new();
    reader
        .take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut data)
        .map_err(|error| TrajectoryError::Io {
            file: source.to_owned(),
            error,
        })?;
    if data.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large(source));
    }
    Ok(data)
}

/// The refusal of a file over [`MAX_FILE_BYTES`].
pub(crate) fn too_large(source: &str) -> TrajectoryError {
    TrajectoryError::CsvFile {
        file: source.to_owned(),
        reason: format!(
            "larger than the {} MiB a path file may have",
            MAX_FILE_BYTES >> 20
        ),
    }
}

/// Reads and checks every row of `data`; `source` names it in errors. Line numbers count
/// every line, blank ones included (the reader skips those without counting them).
pub(crate) fn read_rows(
    source: &str,
    data: &[u8],
    limits: &PathLimits,
) -> Result<Rows, TrajectoryError> {
    let file_error = |reason: String| TrajectoryError::CsvFile {
        file: source.to_owned(),
        reason,
    };
    let mut csv = ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(Trim::All)
        .from_reader(data);
    let (mut line, mut counted_to) = (1u64, 0usize);
    let mut record = ByteRecord::new();
    let mut rows = Rows::default();
    let mut header_seen = false;
    loop {
        match csv.read_byte_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(error) => return Err(file_error(format!("cannot read: {error}"))),
        }
        // The reader's position is where it began looking: skipped blank lines first.
        let mut start = record
            .position()
            .and_then(|p| usize::try_from(p.byte()).ok())
            .map_or(counted_to, |b| b.min(data.len()));
        while data.get(start).is_some_and(|b| matches!(b, b'\n' | b'\r')) {
            start += 1;
        }
        line += data[counted_to..start.max(counted_to)]
            .iter()
            .filter(|&&b| b == b'\n')
            .count() as u64;
        counted_to = counted_to.max(start);
        if record.iter().all(<[u8]>::is_empty) {
            continue; // a blank line (only spaces)
        }
        let row = if header_seen {
            data_row(&record, &rows, limits)
        } else {
            header_seen = true;
            header_row(&record)
        };
        let row = row.map_err(|reason| TrajectoryError::CsvLine {
            file: source.to_owned(),
            line: usize::try_from(line).unwrap_or(usize::MAX),
            reason,
        })?;
        if let Some((time_s, angle_rad)) = row {
            rows.times_s.push(time_s);
            rows.angles_rad.push(angle_rad);
            rows.lines.push(line);
        }
    }
    if !header_seen {
        return Err(file_error(format!(
            "empty, expected the header `{}`",
            HEADER.join(",")
        )));
    }
    if rows.times_s.len() < MIN_ROWS {
        return Err(file_error(format!(
            "needs at least {MIN_ROWS} data rows, got {}",
            rows.times_s.len()
        )));
    }
    Ok(rows)
}

/// Checks the header (a UTF-8 byte-order mark allowed); never a data row.
fn header_row(record: &ByteRecord) -> Result<Option<(f64, f64)>, String> {
    let mut fields = record
        .iter()
        .map(|f| f.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(f));
    let first = fields.next().map(<[u8]>::trim_ascii);
    let matches = record.len() == 2
        && first == Some(HEADER[0].as_bytes())
        && fields.next() == Some(HEADER[1].as_bytes());
    if matches {
        Ok(None)
    } else {
        let got: Vec<String> = record.iter().map(quote).collect();
        Err(format!(
            "header must be `{}`, got `{}`",
            HEADER.join(","),
            got.join(",")
        ))
    }
}

/// The checked `(time_s, angle_rad)` of a data row, given the rows before it.
fn data_row(
    record: &ByteRecord,
    rows: &Rows,
    limits: &PathLimits,
) -> Result<Option<(f64, f64)>, String> {
    if rows.times_s.len() >= MAX_ROWS {
        return Err(format!("more than {MAX_ROWS} data rows: resample the path"));
    }
    if record.len() != 2 {
        return Err(format!(
            "expected 2 fields `time_s,angle_rad`, got {}",
            record.len()
        ));
    }
    let time_s = number(&record[0], HEADER[0])?;
    let angle_rad = number(&record[1], HEADER[1])?;
    if time_s < 0.0 {
        return Err(format!("time_s must be >= 0, got {time_s}"));
    }
    if time_s > limits.max_duration_s {
        return Err(format!(
            "time_s {time_s} is beyond the {} s a path may last (max_duration_s)",
            limits.max_duration_s
        ));
    }
    if let Some(&previous_s) = rows.times_s.last() {
        if time_s <= previous_s {
            return Err(format!(
                "time_s not increasing ({time_s} after {previous_s})"
            ));
        }
        if time_s - previous_s < MIN_STEP_S {
            return Err(format!(
                "time_s step below {MIN_STEP_S} s ({time_s} after {previous_s})"
            ));
        }
    }
    if !angle_within_limit(angle_rad) {
        return Err(format!(
            "angle_rad must be within ±{MAX_ANGLE_DEG} deg ({:.4} rad), got {angle_rad}",
            MAX_ANGLE_DEG.to_radians()
        ));
    }
    for (bound, key, beyond) in [
        (
            limits.angle_min_rad,
            "angle_min_rad",
            angle_rad < limits.angle_min_rad,
        ),
        (
            limits.angle_max_rad,
            "angle_max_rad",
            angle_rad > limits.angle_max_rad,
        ),
    ] {
        if beyond {
            return Err(format!(
                "angle_rad {angle_rad} is beyond the limit {bound:.4} rad ({:.2} deg, {key})",
                bound.to_degrees()
            ));
        }
    }
    Ok(Some((time_s, angle_rad)))
}

/// A finite number in `field` of column `column`, or the reason why not.
fn number(field: &[u8], column: &str) -> Result<f64, String> {
    let Ok(text) = std::str::from_utf8(field) else {
        return Err(format!("{column} is not UTF-8 text: `{}`", quote(field)));
    };
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("{column} must be finite, got {v}")),
        Err(_) => Err(format!("{column} is not a number: `{}`", quote(field))),
    }
}

/// `field` as text for a message: lossy UTF-8, at most [`QUOTE_CHARS`] characters.
fn quote(field: &[u8]) -> String {
    let text = String::from_utf8_lossy(field);
    match text.char_indices().nth(QUOTE_CHARS) {
        Some((cut, _)) => format!("{}...", &text[..cut]),
        None => text.into_owned(),
    }
}
