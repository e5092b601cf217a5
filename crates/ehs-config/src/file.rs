//! Reading a configuration file: only a regular file is read (a FIFO would block the
//! reader and a device might never end), opened without blocking, of bounded size.

use std::fs::{File, Metadata, OpenOptions};
use std::io::Read as _;
use std::os::unix::fs::{FileTypeExt as _, OpenOptionsExt as _};
use std::path::Path;

/// Largest configuration file read, bytes (the shipped one is about 10 kB).
pub(crate) const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// The text of the regular file at `path` (symbolic links followed); otherwise why
/// not, starting with "cannot read".
pub(crate) fn read_config_file(path: &Path) -> Result<String, String> {
    let cannot = |why: String| format!("cannot read: {why}");
    // Refuse before opening, so that no FIFO or device is ever opened ...
    let meta = std::fs::metadata(path).map_err(|e| cannot(e.to_string()))?;
    regular(&meta).map_err(cannot)?;
    let mut file: File = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| cannot(e.to_string()))?;
    // ... and check what was opened, in case the path changed in between.
    let meta = file.metadata().map_err(|e| cannot(e.to_string()))?;
    regular(&meta).map_err(cannot)?;
    let mut text = String::new();
    (&mut file)
        .take(MAX_CONFIG_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| cannot(e.to_string()))?;
    if text.len() as u64 > MAX_CONFIG_BYTES {
        return Err(cannot(format!(
            "larger than {MAX_CONFIG_BYTES} bytes, not a configuration"
        )));
    }
    Ok(text)
}

/// `Ok` for a regular file, else what it is.
fn regular(meta: &Metadata) -> Result<(), String> {
    let t = meta.file_type();
    if t.is_file() {
        return Ok(());
    }
    let what = if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else {
        "not a regular file"
    };
    Err(format!("{what}, not a regular file"))
}

#[cfg(test)]
mod tests {
    use std::process::Command;
    use std::sync::mpsc;
    use std::time::Duration;

    use super::*;

    /// `read_config_file(path)`, failing the test if it blocks for 5 s.
    fn read_within_5_s(path: &Path) -> Result<String, String> {
        let (tx, rx) = mpsc::channel();
        let owned = path.to_owned();
        std::thread::spawn(move || tx.send(read_config_file(&owned)));
        rx.recv_timeout(Duration::from_secs(5))
            .expect("reading the config blocked")
    }

    #[test]
    fn a_fifo_is_refused_at_once_without_a_writer() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("ehsd.toml");
        let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
        assert!(made.success());
        let e = read_within_5_s(&fifo).unwrap_err();
        assert_eq!(e, "cannot read: a FIFO, not a regular file");
    }

    #[test]
    fn directories_and_devices_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let e = read_within_5_s(dir.path()).unwrap_err();
        assert_eq!(e, "cannot read: a directory, not a regular file");
        for device in ["/dev/null", "/dev/zero"] {
            let e = read_within_5_s(Path::new(device)).unwrap_err();
            assert_eq!(e, "cannot read: a device, not a regular file", "{device}");
        }
    }

    #[test]
    fn a_symlink_to_a_regular_file_is_read_and_a_huge_file_refused() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("real.toml");
        std::fs::write(&file, "[plant]\nJ = 1.0\n").unwrap();
        let link = dir.path().join("link.toml");
        std::os::unix::fs::symlink(&file, &link).unwrap();
        assert_eq!(read_within_5_s(&link).unwrap(), "[plant]\nJ = 1.0\n");
        let huge = dir.path().join("huge.toml");
        let f = File::create(&huge).unwrap();
        f.set_len(MAX_CONFIG_BYTES + 1).unwrap();
        let e = read_within_5_s(&huge).unwrap_err();
        assert!(e.contains("larger than 1048576 bytes"), "{e}");
    }
}
