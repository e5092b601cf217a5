//! Run file names that carry the run's start time.

use std::path::PathBuf;
use std::time::SystemTime;

use crate::Error;

/// A path template with at most one `{start}` in its file name, replaced by the run's
/// start time in UTC, `YYYYMMDDTHHMMSSZ` (e.g. `20261216T190312Z`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunPath {
    template: PathBuf,
}

impl RunPath {
    /// What is replaced.
    pub const START: &'static str = "{start}";

    /// The template `path` (refused if `{start}` is outside the file name or there twice).
    pub fn new(path: impl Into<PathBuf>) -> Result<Self, Error> {
        let template: PathBuf = path.into();
        let text = template.to_string_lossy();
        let in_name = template
            .file_name()
            .map_or(0, |n| n.to_string_lossy().matches(Self::START).count());
        if text.matches(Self::START).count() != in_name || in_name > 1 {
            return Err(Error::Pattern(text.into_owned()));
        }
        Ok(Self { template })
    }

    /// The path of the run that started at `start` (the template itself if it has no
    /// `{start}`).
    pub fn at(&self, start: SystemTime) -> PathBuf {
        let stamp = utc_stamp(
            start
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        );
        PathBuf::from(self.template.to_string_lossy().replace(Self::START, &stamp))
    }
}

/// `secs` since the Unix epoch as `YYYYMMDDTHHMMSSZ` (the proleptic Gregorian calendar).
fn utc_stamp(secs: u64) -> String {
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Days to civil date (H. Hinnant's algorithm), for days >= 0.
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z % 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + u64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z",
        rem / 3_600,
        rem % 3_600 / 60,
        rem % 60
    )
}
