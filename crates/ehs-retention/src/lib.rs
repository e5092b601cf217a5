//! Keeps the run files on disk under a cap: the telemetry CSV, the MCAP recordings and
//! the black boxes, each kind a directory and a file-name pattern ([`Kind`]).
//!
//! [`sweep`] adds up the sizes of the regular files of every kind (symbolic links and
//! directories are neither counted nor touched; other files in the same directories
//! neither), and while the total is over the cap removes the oldest (by modification
//! time, then name) that is not one of the running files. It reports what it removed
//! and whether the running files alone are over the cap. Sizes are the files' lengths.
//! It may block on the file system: call it off the real-time thread.
//!
//! A run file's path may name its run by the start time ([`RunPath`]:
//! `/var/log/ehsd/ehsd-{start}.mcap`), so that each run keeps its own file and the cap
//! decides how many are kept.

use std::io;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// What went wrong.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A pattern with more than one `*` or with a `/`.
    #[error("file pattern '{0}': one '*' at most, no '/'")]
    Pattern(String),
    /// A directory could not be listed.
    #[error("cannot list {dir}: {source}")]
    List {
        /// The directory.
        dir: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// A file could not be removed.
    #[error("cannot remove {path}: {source}")]
    Remove {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
}

/// One kind of run file: the files directly in `dir` whose name matches the pattern.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Kind {
    dir: PathBuf,
    prefix: String,
    suffix: Option<String>,
}

impl Kind {
    /// The files in `dir` named `pattern`: a whole name (`ehsd-telemetry.csv`) or one
    /// `*` standing for any run of characters (`blackbox-*.csv`).
    pub fn new(dir: impl Into<PathBuf>, pattern: &str) -> Result<Self, Error> {
        if pattern.contains('/') || pattern.matches('*').count() > 1 || pattern.is_empty() {
            return Err(Error::Pattern(pattern.into()));
        }
        let (prefix, suffix) = match pattern.split_once('*') {
            Some((p, s)) => (p.to_owned(), Some(s.to_owned())),
            None => (pattern.to_owned(), None),
        };
        Ok(Self {
            dir: dir.into(),
            prefix,
            suffix,
        })
    }

    /// The kind of the single file at `path` (its directory, its whole name).
    pub fn file(path: &Path) -> Result<Self, Error> {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| Error::Pattern(path.display().to_string()))?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        Self::new(dir, name)
    }

    fn matches(&self, name: &str) -> bool {
        match &self.suffix {
            None => name == self.prefix,
            Some(suffix) => {
                name.len() >= self.prefix.len() + suffix.len()
                    && name.starts_with(&self.prefix)
                    && name.ends_with(suffix.as_str())
            }
        }
    }
}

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

    /// The files of every run of this template: `{start}` as `*`.
    pub fn kind(&self) -> Result<Kind, Error> {
        let star = PathBuf::from(self.template.to_string_lossy().replace(Self::START, "*"));
        Kind::file(&star)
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

/// A file the sweep removed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Removed {
    /// Where it was.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
}

/// What a sweep did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Sweep {
    /// The files removed, oldest first.
    pub removed: Vec<Removed>,
    /// The size of the files of every kind left, bytes.
    pub kept_bytes: u64,
    /// The running files alone are over the cap (nothing else is left to remove).
    pub over_cap: bool,
}

struct Candidate {
    path: PathBuf,
    canonical: PathBuf,
    bytes: u64,
    modified: SystemTime,
}

/// Removes the oldest files of `kinds` that are not `running` until their total size is
/// at most `cap_bytes`. A directory that does not exist has no files; a file that
/// vanishes meanwhile is not an error.
pub fn sweep(cap_bytes: u64, kinds: &[Kind], running: &[&Path]) -> Result<Sweep, Error> {
    let running: Vec<PathBuf> = running.iter().map(|p| canonical(p)).collect();
    let mut files = list(kinds)?;
    let mut total: u64 = files.iter().map(|f| f.bytes).sum();
    files.sort_by(|a, b| a.modified.cmp(&b.modified).then(a.path.cmp(&b.path)));
    let mut sweep = Sweep::default();
    for f in files {
        if total <= cap_bytes {
            break;
        }
        if running.contains(&f.canonical) {
            continue;
        }
        match std::fs::remove_file(&f.path) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(Error::Remove {
                    path: f.path,
                    source,
                });
            }
        }
        total -= f.bytes;
        sweep.removed.push(Removed {
            path: f.path,
            bytes: f.bytes,
        });
    }
    sweep.kept_bytes = total;
    sweep.over_cap = total > cap_bytes;
    Ok(sweep)
}

/// The regular files of every kind, each once.
fn list(kinds: &[Kind]) -> Result<Vec<Candidate>, Error> {
    let mut files: Vec<Candidate> = Vec::new();
    for kind in kinds {
        let entries = match std::fs::read_dir(&kind.dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
            Err(source) => {
                return Err(Error::List {
                    dir: kind.dir.clone(),
                    source,
                });
            }
        };
        for entry in entries {
            let entry = entry.map_err(|source| Error::List {
                dir: kind.dir.clone(),
                source,
            })?;
            let name = entry.file_name();
            if !name.to_str().is_some_and(|n| kind.matches(n)) {
                continue;
            }
            // Not followed: a link is not a run file.
            let Ok(meta) = entry.path().symlink_metadata() else {
                continue;
            };
            if !meta.is_file() {
                continue;
            }
            let path = entry.path();
            let canonical = canonical(&path);
            if files.iter().any(|f| f.canonical == canonical) {
                continue;
            }
            files.push(Candidate {
                path,
                canonical,
                bytes: meta.len(),
                modified: meta.modified().unwrap_or(SystemTime::UNIX_EPOCH),
            });
        }
    }
    Ok(files)
}

/// `path` with links and `..` resolved where it exists; as given (made absolute) where not.
fn canonical(path: &Path) -> PathBuf {
    path.canonicalize().unwrap_or_else(|_| {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    })
}
