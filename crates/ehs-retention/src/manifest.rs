//! The daemon's own list of the run files it wrote: who it is, and for each file its
//! path, the run that wrote it, its device, inode and owner, its size once finished and
//! the fault it holds (a black box).
//!
//! One line per file, the path last: `RUN DEV INO UID BORN_NS|- BYTES|- MTIME_NS|-
//! FAULT_UNIX_MS|- FAULT_T_S|- PATH`, under a first line `ehsd run files v1 ID LABEL`. It is rewritten whole (a
//! temporary file renamed over it), so that a crash leaves the old list or the new one.

use std::fs;
use std::io::{self, Write};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crate::{Error, absolute};

/// The first words of a list's first line (then the owner's id and label).
const MAGIC: &str = "ehsd run files v1";

/// Who wrote the files: a daemon known by a path (its control socket's), the same across
/// its restarts and another for another daemon.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Owner {
    id: String,
    label: String,
}

impl Owner {
    /// The daemon known by `identity`, made [`absolute`] (so that a relative path names
    /// the same daemon from any working directory).
    pub fn new(identity: &Path) -> Self {
        let abs = absolute(identity);
        Self {
            id: format!("{:016x}", fnv1a(abs.as_os_str().as_bytes())),
            label: abs.to_string_lossy().replace(['\n', '\r'], "?"),
        }
    }

    /// A short hex digest of the identity: the list's file name carries it.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The identity as the list's first line gives it.
    pub fn label(&self) -> &str {
        &self.label
    }
}

/// FNV-1a, 64 bits: a digest that stays the same across builds and platforms.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The fault a black box holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    /// When it was written, on the wall clock (kept to the millisecond): the keep time
    /// runs from here.
    pub at: SystemTime,
    /// When the fault latched on the run's own clock (telemetry `t_s`), s.
    pub t_s: f64,
}

/// What a file being listed is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Claim {
    /// A file still being written (the running CSV or recording): its size is recorded
    /// when it is finished ([`Manifest::finish`]).
    Writing,
    /// A finished black box of a fault.
    Fault(Fault),
}

/// A finished file as it was left.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Finished {
    /// Its size, bytes.
    pub bytes: u64,
    /// Its modification time, ns since the Unix epoch.
    pub modified_ns: i128,
}

impl Finished {
    fn of(meta: &fs::Metadata) -> Self {
        Self {
            bytes: meta.len(),
            modified_ns: i128::from(meta.mtime()) * 1_000_000_000 + i128::from(meta.mtime_nsec()),
        }
    }
}

/// The creation time of the file of `meta`, ns since the Unix epoch (`None` where the
/// file system keeps none).
fn born_ns(meta: &fs::Metadata) -> Option<i128> {
    let born = meta.created().ok()?;
    Some(match born.duration_since(UNIX_EPOCH) {
        Ok(d) => i128::try_from(d.as_nanos()).ok()?,
        Err(e) => -i128::try_from(e.duration().as_nanos()).ok()?,
    })
}

/// One file on the list.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Where it is ([`absolute`]).
    pub path: PathBuf,
    /// The run that wrote it.
    pub run: String,
    /// Its device, inode and owner when it was listed.
    pub dev: u64,
    /// See `dev`.
    pub ino: u64,
    /// See `dev`.
    pub uid: u32,
    /// Its creation time, ns since the Unix epoch, where the file system keeps one: an
    /// inode number used again for another file does not pass for it.
    pub born_ns: Option<i128>,
    /// Its size and modification time when finished (`None` while it is being written).
    pub finished: Option<Finished>,
    /// The fault it holds (a black box).
    pub fault: Option<Fault>,
}

impl Entry {
    /// Whether `meta` (not followed) is still the file that was listed: a regular file
    /// with the same device, inode, owner and creation time (where kept) and, once
    /// finished, the same size and modification time.
    pub fn is(&self, meta: &fs::Metadata) -> bool {
        meta.is_file()
            && (meta.dev(), meta.ino(), meta.uid()) == (self.dev, self.ino, self.uid)
            && self.born_ns.is_none_or(|b| born_ns(meta) == Some(b))
            && self.finished.is_none_or(|f| f == Finished::of(meta))
    }

    fn line(&self) -> String {
        let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
        let at_ms = self.fault.map(|f| {
            let ms = f.at.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis());
            ms.to_string()
        });
        format!(
            "{} {} {} {} {} {} {} {} {} {}",
            self.run,
            self.dev,
            self.ino,
            self.uid,
            opt(self.born_ns.map(|b| b.to_string())),
            opt(self.finished.map(|f| f.bytes.to_string())),
            opt(self.finished.map(|f| f.modified_ns.to_string())),
            opt(at_ms),
            opt(self.fault.map(|f| f.t_s.to_string())),
            self.path.display()
        )
    }

    fn parse(line: &str) -> Option<Self> {
        let f: Vec<&str> = line.splitn(10, ' ').collect();
        let [
            run,
            dev,
            ino,
            uid,
            born,
            bytes,
            modified_ns,
            at_ms,
            t_s,
            path,
        ] = f[..]
        else {
            return None;
        };
        let fault = match (at_ms, t_s) {
            ("-", "-") => None,
            (ms, t) => Some(Fault {
                at: UNIX_EPOCH + Duration::from_millis(ms.parse().ok()?),
                t_s: t.parse().ok()?,
            }),
        };
        let path = PathBuf::from(path);
        (!run.is_empty() && path.is_absolute()).then_some(())?;
        Some(Self {
            path,
            run: run.into(),
            dev: dev.parse().ok()?,
            ino: ino.parse().ok()?,
            uid: uid.parse().ok()?,
            born_ns: match born {
                "-" => None,
                b => Some(b.parse().ok()?),
            },
            finished: match (bytes, modified_ns) {
                ("-", "-") => None,
                (b, m) => Some(Finished {
                    bytes: b.parse().ok()?,
                    modified_ns: m.parse().ok()?,
                }),
            },
            fault,
        })
    }
}

/// A daemon's list of its run files, in a directory of its files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Manifest {
    path: PathBuf,
    owner: Owner,
}

impl Manifest {
    /// The list of `owner` in `dir`: `dir/.ehsd-run-files-ID.list`.
    pub fn new(dir: &Path, owner: Owner) -> Self {
        Self {
            path: dir.join(format!(".ehsd-run-files-{}.list", owner.id)),
            owner,
        }
    }

    /// Where the list is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn header(&self) -> String {
        format!("{MAGIC} {} {}", self.owner.id, self.owner.label)
    }

    /// The files listed, and how many lines could not be read (those are left out: their
    /// files are never removed). No list yet: none.
    pub fn entries(&self) -> Result<(Vec<Entry>, usize), Error> {
        let bytes = match fs::read(&self.path) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
            Err(source) => return Err(self.error(source)),
        };
        let text = String::from_utf8_lossy(&bytes);
        let mut lines = text.lines();
        match lines.next() {
            None => return Ok((Vec::new(), 0)),
            Some(first) if first == self.header() => {}
            Some(first) => {
                return Err(Error::Foreign {
                    path: self.path.clone(),
                    found: first.chars().take(200).collect(),
                });
            }
        }
        let (mut entries, mut unreadable) = (Vec::new(), 0);
        for line in lines.filter(|l| !l.is_empty()) {
            match Entry::parse(line) {
                Some(e) => entries.push(e),
                None => unreadable += 1,
            }
        }
        Ok((entries, unreadable))
    }

    /// Writes the list anew with `entries` (its directory created if need be).
    pub(crate) fn save(&self, entries: &[Entry]) -> Result<(), Error> {
        let mut text = self.header();
        text.push('\n');
        for e in entries {
            text.push_str(&e.line());
            text.push('\n');
        }
        let mut tmp = self.path.clone().into_os_string();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let write = || -> io::Result<()> {
            if let Some(dir) = self.path.parent() {
                fs::create_dir_all(dir)?;
            }
            let mut f = fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            fs::rename(&tmp, &self.path)
        };
        write().map_err(|source| self.error(source))
    }

    /// Lists the file at `path`, written by `run` (a word: no spaces), as it is now;
    /// an earlier entry of the same path is replaced. A file that is not a regular file
    /// or whose path is not UTF-8 or has a line break is refused (it is then never
    /// removed).
    pub fn claim(&self, path: &Path, run: &str, claim: Claim) -> Result<(), Error> {
        let path = absolute(path);
        let refuse = |why: &str| Error::Claim {
            path: path.clone(),
            why: why.into(),
        };
        if run.is_empty() || run.contains(char::is_whitespace) {
            return Err(refuse("the run's name must be one word"));
        }
        if path.to_str().is_none_or(|p| p.contains(['\n', '\r'])) {
            return Err(refuse("its path is not UTF-8 or has a line break"));
        }
        let meta = fs::symlink_metadata(&path).map_err(|source| Error::Stat {
            path: path.clone(),
            source,
        })?;
        if !meta.is_file() {
            return Err(refuse("not a regular file"));
        }
        let entry = Entry {
            path,
            run: run.into(),
            dev: meta.dev(),
            ino: meta.ino(),
            uid: meta.uid(),
            born_ns: born_ns(&meta),
            finished: matches!(claim, Claim::Fault(_)).then(|| Finished::of(&meta)),
            fault: match claim {
                Claim::Writing => None,
                Claim::Fault(f) => Some(f),
            },
        };
        let (mut entries, _) = self.entries()?;
        entries.retain(|e| e.path != entry.path);
        entries.push(entry);
        self.save(&entries)
    }

    /// Records the size and modification time of the listed file at `path` now that it
    /// is finished (nothing if it is not listed, gone or no longer the file listed).
    pub fn finish(&self, path: &Path) -> Result<(), Error> {
        let path = absolute(path);
        let (mut entries, _) = self.entries()?;
        let Some(entry) = entries.iter_mut().find(|e| e.path == path) else {
            return Ok(());
        };
        let Ok(meta) = fs::symlink_metadata(&path) else {
            return Ok(());
        };
        entry.finished = None;
        if !entry.is(&meta) {
            return Ok(());
        }
        entry.finished = Some(Finished::of(&meta));
        self.save(&entries)
    }

    fn error(&self, source: io::Error) -> Error {
        Error::List {
            path: self.path.clone(),
            source,
        }
    }
}
