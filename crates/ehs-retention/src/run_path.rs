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
        let stamp = utc_stamp(start);
        PathBuf::from(self.template.to_string_lossy().replace(Self::START, &stamp))
    }
}

/// `start` as `YYYYMMDDTHHMMSSZ` in UTC: RFC 3339 to the second without its separators.
fn utc_stamp(start: SystemTime) -> String {
    humantime::format_rfc3339_seconds(start)
        .to_string()
        .replace(['-', ':'], "")
}
