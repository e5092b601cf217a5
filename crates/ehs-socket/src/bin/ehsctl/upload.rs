//! `ehsctl trajectory FILE.csv`: the file is read here, with the user's own rights,
//! and its text sent to the daemon, which opens no file a client names.

use std::fs::OpenOptions;
use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;

use ehs_socket::{MAX_UPLOAD_BYTES, Request};

use crate::printable::printable;

/// The upload of the CSV file at `path`: a regular file of at most
/// [`MAX_UPLOAD_BYTES`], UTF-8, whose request fits that limit too.
pub fn request(path: &str, joint: Option<String>) -> Result<Request, String> {
    let shown = printable(path).into_owned();
    let absolute = std::path::absolute(path).map_err(|e| format!("{shown}: {e}"))?;
    // Nonblocking, so that a FIFO cannot hang the open; reads of a file are unaffected.
    let mut file = OpenOptions::new()
        .read(true)
        .custom_flags(nix::fcntl::OFlag::O_NONBLOCK.bits())
        .open(&absolute)
        .map_err(|e| format!("cannot open the trajectory file {shown}: {}", describe(&e)))?;
    let meta = file.metadata().map_err(|e| format!("{shown}: {e}"))?;
    if !meta.is_file() {
        return Err(format!("the trajectory file {shown} is not a regular file"));
    }
    let too_big = |bytes: u64| {
        format!(
            "the trajectory file {shown} has {bytes} bytes, over the {MAX_UPLOAD_BYTES} an \
             upload may have: resample the path"
        )
    };
    if meta.len() > MAX_UPLOAD_BYTES as u64 {
        return Err(too_big(meta.len()));
    }
    let mut data = Vec::new();
    (&mut file)
        .take(MAX_UPLOAD_BYTES as u64 + 1)
        .read_to_end(&mut data)
        .map_err(|e| format!("cannot read the trajectory file {shown}: {}", describe(&e)))?;
    let csv = String::from_utf8(data)
        .map_err(|_| format!("the trajectory file {shown} is not UTF-8 text"))?;
    let request = Request::UploadTrajectory {
        name: printable(&absolute.to_string_lossy()).into_owned(),
        csv,
        joint,
    };
    let line = serde_json::to_vec(&request).map_err(|e| e.to_string())?;
    // With its schema_version the line is a few bytes longer still.
    if line.len() + 20 > MAX_UPLOAD_BYTES {
        return Err(too_big(line.len() as u64));
    }
    Ok(request)
}

/// The system's text for an I/O error, without "(os error N)".
fn describe(e: &std::io::Error) -> String {
    e.raw_os_error().map_or_else(
        || e.to_string(),
        |code| nix::errno::Errno::from_raw(code).desc().to_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_read_and_named_absolute() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("walk.csv");
        std::fs::write(&path, "time_s,angle_rad\n0,0\n1,0.1\n").unwrap();
        let Request::UploadTrajectory { name, csv, .. } =
            request(path.to_str().unwrap(), None).unwrap()
        else {
            panic!("not an upload");
        };
        assert_eq!(name, path.to_str().unwrap());
        assert_eq!(csv, "time_s,angle_rad\n0,0\n1,0.1\n");
    }

    #[test]
    fn what_is_not_a_small_regular_text_file_is_refused_here() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo.csv");
        nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::S_IRWXU).unwrap();
        let err = request(fifo.to_str().unwrap(), None).unwrap_err();
        assert!(err.ends_with("is not a regular file"), "{err}");

        let big = dir.path().join("big.csv");
        std::fs::write(&big, vec![b'0'; MAX_UPLOAD_BYTES + 1]).unwrap();
        assert!(
            request(big.to_str().unwrap(), None)
                .unwrap_err()
                .contains("over the 1048576")
        );

        let binary = dir.path().join("bin.csv");
        std::fs::write(&binary, b"\xff\xfe").unwrap();
        assert!(
            request(binary.to_str().unwrap(), None)
                .unwrap_err()
                .ends_with("is not UTF-8 text")
        );

        let err = request("/nonexistent/walk.csv", None).unwrap_err();
        assert_eq!(
            err,
            "cannot open the trajectory file /nonexistent/walk.csv: No such file or directory"
        );
    }
}
