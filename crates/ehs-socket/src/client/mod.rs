//! A blocking client for the control socket (used by `ehsctl`), and for the e-stop
//! socket ([`send_estop`]). It trusts an answer only from a daemon it may take for
//! ehsd ([`trust`]).

mod estop;
mod trust;

pub use estop::send_estop;

use std::io;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::Peer;
use crate::io::{LineReader, ReadError, describe, send_all};
use crate::protocol::{Request, Response, SCHEMA_VERSION, SchemaError, check_response_schema};

/// How long the client waits for each line from the daemon.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(5);
/// Longest line the client accepts from the daemon, bytes.
pub const MAX_RESPONSE_BYTES: usize = 64 * 1024;

/// What went wrong talking to the daemon; each message is one line.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The socket could not be reached.
    #[error("cannot connect to ehsd at {}: {}{}", path.display(), describe(cause), connect_hint(cause))]
    Connect {
        /// The socket path.
        path: PathBuf,
        /// The cause.
        cause: io::Error,
    },
    /// Sending or receiving failed.
    #[error("connection to ehsd failed: {}", describe(.0))]
    Io(io::Error),
    /// The daemon sent nothing in time.
    #[error("ehsd did not answer within {} s", .0.as_secs_f64())]
    TimedOut(Duration),
    /// The daemon closed the connection.
    #[error("ehsd closed the connection")]
    Closed,
    /// The daemon sent something that is not a valid response.
    #[error("invalid response from ehsd: {0}")]
    Invalid(String),
    /// The daemon speaks another version of the protocol.
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// The process serving the socket is not one the client may take for ehsd (e.g. a
    /// user's own listening socket at the path): nothing it says is believed.
    #[error(
        "refusing to trust {}: it is served by uid {} (pid {}), neither root, nor you, nor \
         the owner of a socket only that owner could have put there ({reason})",
        path.display(), peer.uid, peer.pid
    )]
    Untrusted {
        /// The socket path.
        path: PathBuf,
        /// Who serves it, as the kernel says.
        peer: Peer,
        /// Why its owner is not trusted either.
        reason: String,
    },
}

/// A request as `ehsctl` sends it: with this crate's [`SCHEMA_VERSION`].
#[derive(Serialize)]
struct Versioned<'a> {
    #[serde(flatten)]
    request: &'a Request,
    schema_version: u32,
}

fn connect_hint(cause: &io::Error) -> &'static str {
    match cause.kind() {
        io::ErrorKind::NotFound | io::ErrorKind::ConnectionRefused => " (is ehsd running?)",
        io::ErrorKind::PermissionDenied => " (is your user in the socket's group?)",
        _ => "",
    }
}

/// One connection to the daemon.
#[derive(Debug)]
pub struct Client {
    stream: UnixStream,
    reader: LineReader,
}

impl Client {
    /// Connects to the socket at `path`, if the process serving it is trusted
    /// (`SO_PEERCRED`: root, this user, or the owner of a socket only it could have
    /// put at `path`); nothing is sent to another.
    pub fn connect(path: impl AsRef<Path>) -> Result<Self, ClientError> {
        let path = path.as_ref();
        let stream = UnixStream::connect(path).map_err(|cause| ClientError::Connect {
            path: path.to_path_buf(),
            cause,
        })?;
        let peer = Peer::of(&stream).map_err(ClientError::Io)?;
        trust::check(path, &peer)?;
        stream
            .set_write_timeout(Some(REPLY_TIMEOUT))
            .map_err(ClientError::Io)?;
        Ok(Self {
            stream,
            reader: LineReader::new(MAX_RESPONSE_BYTES),
        })
    }

    /// Sends `request` as one line, with the protocol's `schema_version`.
    pub fn send(&mut self, request: &Request) -> Result<(), ClientError> {
        let line = request_line(request)?;
        send_all(&self.stream, &line).map_err(ClientError::Io)
    }

    /// The next line from the daemon, without its newline.
    pub fn read_line(&mut self) -> Result<String, ClientError> {
        let deadline = Instant::now() + REPLY_TIMEOUT;
        match self.reader.read_line(&self.stream, deadline) {
            Ok(Some(line)) => {
                String::from_utf8(line).map_err(|_| ClientError::Invalid("not valid UTF-8".into()))
            }
            Ok(None) => Err(ClientError::Closed),
            Err(ReadError::TimedOut) => Err(ClientError::TimedOut(REPLY_TIMEOUT)),
            Err(ReadError::TooLong) => Err(ClientError::Invalid(format!(
                "line longer than {MAX_RESPONSE_BYTES} bytes"
            ))),
            Err(ReadError::Io(e)) if e.kind() == io::ErrorKind::ConnectionReset => {
                Err(ClientError::Closed)
            }
            Err(ReadError::Io(e)) => Err(ClientError::Io(e)),
        }
    }

    /// Sends `request` and reads its response, returning it with its raw line. A
    /// response of another `schema_version` is an error naming both versions.
    pub fn request(&mut self, request: &Request) -> Result<(Response, String), ClientError> {
        self.send(request)?;
        let line = self.read_line()?;
        Ok((parse_response(&line)?, line))
    }
}

/// A request line as `ehsctl` sends it, with this crate's [`SCHEMA_VERSION`].
fn request_line(request: &Request) -> Result<Vec<u8>, ClientError> {
    let versioned = Versioned {
        request,
        schema_version: SCHEMA_VERSION,
    };
    let mut line =
        serde_json::to_vec(&versioned).map_err(|e| ClientError::Invalid(e.to_string()))?;
    line.push(b'\n');
    Ok(line)
}

/// A response line, checked for its `schema_version`.
fn parse_response(line: &str) -> Result<Response, ClientError> {
    let invalid = |e: serde_json::Error| ClientError::Invalid(e.to_string());
    let value: serde_json::Value = serde_json::from_str(line).map_err(invalid)?;
    check_response_schema(&value)?;
    Response::deserialize(value).map_err(invalid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connect_errors_name_the_path_the_cause_and_a_hint() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("none.sock");
        let err = Client::connect(&path).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "cannot connect to ehsd at {}: No such file or directory (is ehsd running?)",
                path.display()
            )
        );
    }

    #[test]
    fn a_closed_or_garbled_reply_is_an_error() {
        let (a, b) = UnixStream::pair().unwrap();
        let mut client = Client {
            stream: a,
            reader: LineReader::new(MAX_RESPONSE_BYTES),
        };
        send_all(&b, b"{\"ok\":1,\"schema_version\":4}\n").unwrap();
        let err = client.request(&Request::Status).unwrap_err();
        assert_eq!(
            err.to_string(),
            "invalid response from ehsd: `ok` must be true or false"
        );
        send_all(&b, b"{\"ok\":true,\"schema_version\":1}\n").unwrap();
        let err = client.request(&Request::Status).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("ehsd speaks socket schema_version 1,")
        );
        let mut sent = Vec::new();
        let mut byte = [0u8; 1];
        while sent.last() != Some(&b'\n') {
            std::io::Read::read_exact(&mut &b, &mut byte).unwrap();
            sent.push(byte[0]);
        }
        assert_eq!(sent, b"{\"cmd\":\"status\",\"schema_version\":4}\n");
        drop(b);
        assert!(matches!(client.read_line(), Err(ClientError::Closed)));
    }
}
