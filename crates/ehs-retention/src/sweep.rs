//! The sweep: the listed files kept under the cap, oldest first, never this run's
//! running files nor the black boxes of a fault still held.

use std::io;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use crate::{Entry, Error, Manifest};

/// What a sweep keeps, and when.
#[derive(Clone, Copy, Debug)]
pub struct Policy<'a> {
    /// The cap on the listed files' total size, bytes.
    pub cap_bytes: u64,
    /// This run (as its files were claimed): its files being written are never removed.
    pub run: &'a str,
    /// The wall clock now.
    pub now: SystemTime,
    /// How long after its fault a black box is kept ([`crate::Fault::at`]).
    pub keep_fault: Duration,
    /// This run's fault latched since this time of the run's own clock, s (`None`: no
    /// fault latched): its black boxes from then on are kept.
    pub latched_since_t_s: Option<f64>,
}

impl Policy<'_> {
    /// Whether `entry` is a black box of a fault still latched or younger than the keep
    /// time (one of a time ahead of the clock is kept too).
    pub fn holds(&self, entry: &Entry) -> bool {
        let Some(fault) = entry.fault else {
            return false;
        };
        let latched =
            entry.run == self.run && self.latched_since_t_s.is_some_and(|t| fault.t_s >= t);
        let recent = self
            .now
            .duration_since(fault.at)
            .map_or(true, |age| age < self.keep_fault);
        latched || recent
    }
}

/// A run file and its size.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunFile {
    /// Where it is.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
}

/// What a sweep did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Sweep {
    /// The files removed, oldest first.
    pub removed: Vec<RunFile>,
    /// This run's files being written (counted, never removed).
    pub running: Vec<RunFile>,
    /// The black boxes of a fault still held that the cap would have removed otherwise,
    /// oldest first: the cap is over because of them.
    pub fault_kept: Vec<RunFile>,
    /// Listed files that are no longer the files listed (another inode, device, owner or
    /// creation time, or another size or modification time than when finished): left
    /// alone and taken off the list.
    pub replaced: Vec<PathBuf>,
    /// Lines of the list that could not be read (left out of it: never removed).
    pub unreadable_lines: usize,
    /// The size of the listed files left, bytes.
    pub kept_bytes: u64,
    /// The files left are over the cap (none left that may be removed).
    pub over_cap: bool,
}

struct Candidate {
    file: RunFile,
    modified: SystemTime,
    held: bool,
}

/// Removes the oldest files on `list` that `policy` does not keep until their total size
/// is at most its cap, and takes the files gone, replaced or removed off the list. A
/// listed file that vanishes meanwhile is not an error.
pub fn sweep(list: &Manifest, policy: &Policy<'_>) -> Result<Sweep, Error> {
    let (entries, unreadable_lines) = list.entries()?;
    let mut s = Sweep {
        unreadable_lines,
        ..Sweep::default()
    };
    let mut changed = unreadable_lines > 0;
    let (mut keep, mut candidates, mut total) = (Vec::new(), Vec::new(), 0u64);
    for entry in entries {
        let meta = match entry.path.symlink_metadata() {
            Ok(meta) => meta,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                changed = true;
                continue;
            }
            Err(source) => {
                return Err(Error::Stat {
                    path: entry.path,
                    source,
                });
            }
        };
        if !entry.is(&meta) {
            changed = true;
            s.replaced.push(entry.path);
            continue;
        }
        let file = RunFile {
            path: entry.path.clone(),
            bytes: meta.len(),
        };
        total += file.bytes;
        if entry.finished.is_none() && entry.run == policy.run {
            s.running.push(file);
        } else {
            candidates.push(Candidate {
                file,
                modified: meta.modified().unwrap_or(SystemTime::UNIX_EPOCH),
                held: policy.holds(&entry),
            });
        }
        keep.push(entry);
    }
    candidates.sort_by(|a, b| (a.modified, &a.file.path).cmp(&(b.modified, &b.file.path)));
    let mut failed = None;
    for c in candidates {
        if total <= policy.cap_bytes {
            break;
        }
        if c.held {
            s.fault_kept.push(c.file);
            continue;
        }
        match std::fs::remove_file(&c.file.path) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(source) => {
                failed = Some(Error::Remove {
                    path: c.file.path,
                    source,
                });
                break;
            }
        }
        changed = true;
        total -= c.file.bytes;
        keep.retain(|e| e.path != c.file.path);
        s.removed.push(c.file);
    }
    let saved = if changed { list.save(&keep) } else { Ok(()) };
    if let Some(e) = failed {
        return Err(e);
    }
    saved?;
    s.kept_bytes = total;
    s.over_cap = total > policy.cap_bytes;
    Ok(s)
}
