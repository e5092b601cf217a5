//! The live telemetry stream for PlotJuggler's UDP server (its JSON parser): one flat
//! JSON object per datagram: `timestamp` in seconds and numeric fields only.
//!
//! [`Stream::offer`] takes every record with its time on the run's clock and sends at
//! most one per `1 / rate_hz` of that time ([`Decimator`]), so the stream's rate is the
//! same whatever the machine does. The socket is non-blocking and connected: a datagram
//! the kernel cannot take at once, and one refused because nobody listens, is counted
//! ([`Counters::send_errors`]) and dropped, never an error of the caller. The stream is
//! unauthenticated and unencrypted: it carries a person's movement data to whoever is at
//! the target address.

use std::io;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

use serde::Serialize;
use serde_json::{Map, Value};

/// The highest rate accepted, Hz.
pub const MAX_RATE_HZ: f64 = 10_000.0;

/// Why a stream could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The target is not `HOST:PORT`, or it does not resolve.
    #[error("stream target '{target}': {reason}")]
    Target {
        /// As given.
        target: String,
        /// Why.
        reason: String,
    },
    /// The rate is not in (0, [`MAX_RATE_HZ`]].
    #[error("stream rate {0} Hz must be in (0, 10000]")]
    Rate(f64),
    /// The socket could not be set up.
    #[error("cannot open the stream's UDP socket to {target}: {source}")]
    Socket {
        /// The resolved target.
        target: SocketAddr,
        /// Why.
        source: io::Error,
    },
}

/// Keeps one record per `1 / rate_hz` of the records' time: the first record of each
/// slot `floor(t_s * rate_hz)`.
#[derive(Clone, Debug)]
pub struct Decimator {
    rate_hz: f64,
    last_slot: Option<u64>,
}

impl Decimator {
    /// At `rate_hz` (callers check the range).
    pub fn new(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            last_slot: None,
        }
    }

    /// Whether the record at `t_s` is kept (never for a time that is not finite, negative,
    /// or in a slot already kept).
    pub fn take(&mut self, t_s: f64) -> bool {
        if !(t_s.is_finite() && t_s >= 0.0) {
            return false;
        }
        // The tolerance keeps records whose time is a float's hair below a slot's start
        // (k * 0.001 * 200 for k = 5 is 0.99999...) in that slot.
        let slot = (t_s * self.rate_hz + 1e-6).floor() as u64;
        if self.last_slot.is_some_and(|last| slot <= last) {
            return false;
        }
        self.last_slot = Some(slot);
        true
    }
}

/// What the stream did with a record.
#[derive(Debug)]
pub enum Outcome {
    /// Not sent: decimated away (or its time is not finite).
    Skipped,
    /// Sent as one datagram.
    Sent,
    /// Not sent: the error (counted).
    Failed(io::Error),
}

/// What a stream has done so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Counters {
    /// Datagrams sent.
    pub sent: u64,
    /// Datagrams dropped because the send failed (nobody listening, the socket's buffer
    /// full, no route) or the record did not encode.
    pub send_errors: u64,
}

/// A UDP stream to one target.
#[derive(Debug)]
pub struct Stream {
    socket: UdpSocket,
    target: SocketAddr,
    decimator: Decimator,
    counters: Counters,
    buf: Vec<u8>,
}

impl Stream {
    /// A stream to `target` (`HOST:PORT`, e.g. `127.0.0.1:9870` or `[::1]:9870`; a host
    /// name is resolved now) at `rate_hz`.
    pub fn open(target: &str, rate_hz: f64) -> Result<Self, OpenError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
            return Err(OpenError::Rate(rate_hz));
        }
        let bad = |reason: String| OpenError::Target {
            target: target.into(),
            reason,
        };
        let addr = target
            .to_socket_addrs()
            .map_err(|e| bad(format!("{e} (expected HOST:PORT)")))?
            .next()
            .ok_or_else(|| bad("resolves to no address".into()))?;
        let local: SocketAddr = if addr.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            ([0u16; 8], 0).into()
        };
        let socket_error = |source| OpenError::Socket {
            target: addr,
            source,
        };
        let socket = UdpSocket::bind(local).map_err(socket_error)?;
        // Connected, so that the kernel reports a refused datagram on the next send.
        socket.connect(addr).map_err(socket_error)?;
        socket.set_nonblocking(true).map_err(socket_error)?;
        Ok(Self {
            socket,
            target: addr,
            decimator: Decimator::new(rate_hz),
            counters: Counters::default(),
            buf: Vec::with_capacity(2048),
        })
    }

    /// The resolved target.
    pub fn target(&self) -> SocketAddr {
        self.target
    }

    /// Offers the record `message` of time `t_s` (s, on the run's clock): sends it if the
    /// decimation keeps it. Never blocks.
    pub fn offer<T: Serialize>(&mut self, t_s: f64, message: &T) -> Outcome {
        self.offer_joints(t_s, &[("", message)])
    }

    /// Offers one period's records of several joints, each `(name, message)`, as one
    /// datagram whose keys are prefixed `name.` (an empty name: no prefix; `timestamp`
    /// stays bare). Never blocks.
    pub fn offer_joints<T: Serialize>(&mut self, t_s: f64, joints: &[(&str, T)]) -> Outcome {
        if !self.decimator.take(t_s) {
            return Outcome::Skipped;
        }
        self.buf.clear();
        let sent = match datagram_into(&mut self.buf, t_s, joints) {
            Ok(()) => self.socket.send(&self.buf).map(|_| ()),
            Err(e) => Err(io::Error::new(io::ErrorKind::InvalidData, e)),
        };
        match sent {
            Ok(()) => {
                self.counters.sent += 1;
                Outcome::Sent
            }
            Err(e) => {
                self.counters.send_errors += 1;
                Outcome::Failed(e)
            }
        }
    }

    /// What the stream has done so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }
}

/// The datagram of `message` at `t_s`: `{"timestamp": t_s, ...}` with `message`'s
/// numeric fields (a boolean as 0 or 1; strings, nulls, non-finite numbers, arrays and
/// nested objects left out).
pub fn datagram<T: Serialize>(t_s: f64, message: &T) -> Result<Vec<u8>, serde_json::Error> {
    let mut buf = Vec::new();
    datagram_into(&mut buf, t_s, &[("", message)])?;
    Ok(buf)
}

/// The datagram of several joints' messages at `t_s` (see [`Stream::offer_joints`]).
fn datagram_into<T: Serialize>(
    buf: &mut Vec<u8>,
    t_s: f64,
    joints: &[(&str, T)],
) -> Result<(), serde_json::Error> {
    let mut out = Map::new();
    out.insert("timestamp".into(), t_s.into());
    for (name, message) in joints {
        let fields = match serde_json::to_value(message)? {
            Value::Object(fields) => fields,
            _ => Map::new(),
        };
        for (key, value) in fields {
            let number = match value {
                Value::Number(n) => Value::Number(n),
                Value::Bool(b) => Value::from(u8::from(b)),
                _ => continue,
            };
            if key == "timestamp" {
                continue;
            }
            if name.is_empty() {
                out.insert(key, number);
            } else {
                out.insert(format!("{name}.{key}"), number);
            }
        }
    }
    serde_json::to_writer(buf, &out)
}

#[cfg(test)]
mod tests;
