//! Keeps the run files a daemon wrote (telemetry CSV, MCAP recordings, black boxes)
//! under a disk cap, and never touches a file it did not write.
//!
//! **Ownership.** A file is the daemon's only if it is on the daemon's own list, a
//! [`Manifest`]: a text file that the daemon writes next to its black boxes, named and
//! headed by the daemon's identity ([`Owner`], e.g. from its control socket's path: the
//! same across restarts, another for another daemon sharing the directory). The writer
//! of a run file lists it as it creates it ([`Manifest::claim`]), with the file's device,
//! inode, owner and creation time, and its size and modification time once it is
//! finished ([`Manifest::finish`]). Names and patterns play no part: a file that is not
//! on the list is never counted nor removed, whatever its name, and neither is a listed
//! file that has since been replaced (another inode, device, owner or creation time, or
//! another size or modification time than when it was finished).
//!
//! **The sweep.** [`sweep`] adds up the sizes of the listed files and, while the total is
//! over the cap, removes the oldest (by modification time, then path) that are neither
//! this run's files being written nor black boxes of a fault that is still latched or
//! younger than the keep time ([`Policy`]). It reports what it removed, what it kept for a
//! fault although over the cap, and whether the running files alone are over it. It may
//! block on the file system: call it off the real-time thread.
//!
//! A run file's path may name its run by the start time ([`RunPath`]:
//! `/var/log/ehsd/ehsd-{start}.mcap`), so that each run keeps its own file and the cap
//! decides how many are kept.

use std::io;
use std::path::{Path, PathBuf};

mod manifest;
mod run_path;
mod sweep;

pub use manifest::{Claim, Entry, Fault, Finished, Manifest, Owner};
pub use run_path::RunPath;
pub use sweep::{Policy, RunFile, Sweep, sweep};

/// What went wrong.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A path template with `{start}` outside the file name or twice.
    #[error("file pattern '{0}': one {{start}} at most, in the file name")]
    Pattern(String),
    /// The list could not be read or written.
    #[error("the list of run files {path}: {source}")]
    List {
        /// The list.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The list at this daemon's path names another owner: it is not used.
    #[error("the list of run files {path} is not this daemon's ({found}): it is left alone")]
    Foreign {
        /// The list.
        path: PathBuf,
        /// Its first line.
        found: String,
    },
    /// A file that cannot go on the list (then it is never removed).
    #[error("cannot list {path}: {why}")]
    Claim {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// A listed file whose status cannot be read.
    #[error("cannot read the status of {path}: {source}")]
    Stat {
        /// The file.
        path: PathBuf,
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

/// `path` as the list records it: absolute, its directory with links and `..` resolved
/// where it exists (the file name itself is not followed).
pub fn absolute(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    match (abs.parent(), abs.file_name()) {
        (Some(dir), Some(name)) => dir.canonicalize().map_or(abs.clone(), |d| d.join(name)),
        _ => abs,
    }
}
