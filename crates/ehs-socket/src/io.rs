//! The client's socket I/O: bounded line reads with a deadline, writes that never raise
//! SIGPIPE, and error texts without "(os error N)" (the server's too).

use std::io::{self, Read};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::time::{Duration, Instant};

use nix::errno::Errno;
use nix::sys::socket::{MsgFlags, send};

/// Longest single blocking read.
const READ_SLICE: Duration = Duration::from_millis(100);

/// Why no line was read.
#[derive(Debug)]
pub(crate) enum ReadError {
    /// The line grew past the limit before its newline.
    TooLong,
    /// The deadline passed before a complete line arrived.
    TimedOut,
    /// The socket failed.
    Io(io::Error),
}

/// Splits a stream into newline-terminated lines of bounded length.
#[derive(Debug)]
pub(crate) struct LineReader {
    pending: Vec<u8>,
    max: usize,
    eof: bool,
}

impl LineReader {
    /// A reader for lines of at most `max` bytes (not counting the newline).
    pub(crate) fn new(max: usize) -> Self {
        Self {
            pending: Vec::new(),
            max,
            eof: false,
        }
    }

    /// The next line without its newline; `Ok(None)` at end of stream. A final line
    /// without a newline is returned as a line.
    pub(crate) fn read_line(
        &mut self,
        stream: &UnixStream,
        deadline: Instant,
    ) -> Result<Option<Vec<u8>>, ReadError> {
        let mut chunk = [0u8; 1024];
        loop {
            if let Some(end) = self.pending.iter().position(|&b| b == b'\n') {
                if end > self.max {
                    return Err(ReadError::TooLong);
                }
                let mut line: Vec<u8> = self.pending.drain(..=end).collect();
                line.pop();
                return Ok(Some(line));
            }
            if self.pending.len() > self.max {
                return Err(ReadError::TooLong);
            }
            if self.eof {
                return Ok((!self.pending.is_empty()).then(|| std::mem::take(&mut self.pending)));
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(ReadError::TimedOut);
            }
            let wait = (deadline - now)
                .min(READ_SLICE)
                .max(Duration::from_millis(1));
            stream.set_read_timeout(Some(wait)).map_err(ReadError::Io)?;
            match (&mut &*stream).read(&mut chunk) {
                Ok(0) => self.eof = true,
                Ok(n) => self.pending.extend_from_slice(&chunk[..n]),
                Err(e) if is_transient(&e) => {}
                Err(e) => return Err(ReadError::Io(e)),
            }
        }
    }
}

/// A read that timed out, would block or was interrupted: try again.
fn is_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

/// Writes all of `bytes` with `MSG_NOSIGNAL`: a peer that went away is an `EPIPE`
/// error, never a SIGPIPE that kills the process. Blocks at most for the stream's
/// write timeout per `send`.
pub(crate) fn send_all(stream: &UnixStream, mut bytes: &[u8]) -> io::Result<()> {
    while !bytes.is_empty() {
        match send(stream.as_raw_fd(), bytes, MsgFlags::MSG_NOSIGNAL) {
            Ok(0) => return Err(io::ErrorKind::WriteZero.into()),
            Ok(n) => bytes = &bytes[n..],
            Err(Errno::EINTR) => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// The system's text for an I/O error ("No such file or directory"), without the
/// "(os error 2)" suffix.
pub(crate) fn describe(error: &io::Error) -> String {
    match error.raw_os_error() {
        Some(code) => Errno::from_raw(code).desc().to_owned(),
        None => error.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;

    fn deadline() -> Instant {
        Instant::now() + Duration::from_secs(2)
    }

    #[test]
    fn splits_lines_keeps_the_rest_and_returns_a_final_partial_line() {
        let (mut a, b) = UnixStream::pair().unwrap();
        a.write_all(b"one\ntwo\nthree").unwrap();
        drop(a);
        let mut reader = LineReader::new(16);
        assert_eq!(reader.read_line(&b, deadline()).unwrap().unwrap(), b"one");
        assert_eq!(reader.read_line(&b, deadline()).unwrap().unwrap(), b"two");
        assert_eq!(reader.read_line(&b, deadline()).unwrap().unwrap(), b"three");
        assert!(reader.read_line(&b, deadline()).unwrap().is_none());
    }

    #[test]
    fn a_line_over_the_limit_is_refused_with_or_without_its_newline() {
        let (mut a, b) = UnixStream::pair().unwrap();
        a.write_all(b"12345\n").unwrap();
        let mut reader = LineReader::new(4);
        assert!(matches!(
            reader.read_line(&b, deadline()),
            Err(ReadError::TooLong)
        ));
        let (mut a, b) = UnixStream::pair().unwrap();
        a.write_all(&[b'x'; 5000]).unwrap();
        let mut reader = LineReader::new(4096);
        assert!(matches!(
            reader.read_line(&b, deadline()),
            Err(ReadError::TooLong)
        ));
    }

    #[test]
    fn times_out() {
        let (_a, b) = UnixStream::pair().unwrap();
        let mut reader = LineReader::new(16);
        let start = Instant::now();
        let soon = start + Duration::from_millis(150);
        assert!(matches!(
            reader.read_line(&b, soon),
            Err(ReadError::TimedOut)
        ));
        assert!(start.elapsed() >= Duration::from_millis(150));
    }

    #[test]
    fn sending_to_a_closed_peer_is_an_error_not_a_signal() {
        let (a, b) = UnixStream::pair().unwrap();
        drop(b);
        let err = send_all(&a, b"x\n").unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::BrokenPipe);
        assert_eq!(describe(&err), "Broken pipe");
    }
}
