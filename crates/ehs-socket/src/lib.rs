//! The ehsd control socket: operators drive the daemon with `ehsctl` over a Unix
//! socket, one JSON request per line, one JSON response per line (`docs/ehsctl.md`).
//!
//! * [`Request`], [`Response`], [`Status`], [`TelemetryLine`]: the protocol, as plain
//!   serde types with no dependency on the daemon, versioned by [`SCHEMA_VERSION`].
//!   [`Request`] is also `ehsctl`'s command line.
//! * [`Server`]: binds the socket and its e-stop socket ([`estop_socket_path`]: mode,
//!   group, stale files, nothing followed) and serves them on non-real-time threads
//!   through a [`Handler`] the daemon implements; who may send which request
//!   ([`Access`], from the peer's `SO_PEERCRED`) and how much one client may hold
//!   ([`SocketLimits`]).
//! * [`Client`]: the blocking client `ehsctl` uses, and [`send_estop`]; both believe
//!   only a daemon they may take for ehsd ([`ClientError::Untrusted`]).
//!
//! ```no_run
//! use std::sync::atomic::AtomicBool;
//!
//! use ehs_socket::{DEFAULT_SOCKET, DEFAULT_SOCKET_MODE, Handler, Request, Response, Server};
//! use ehs_socket::TelemetryLine;
//!
//! struct Supervisor; // holds the RT thread's command queue and status snapshots
//!
//! impl Handler for Supervisor {
//!     fn handle(&self, req: Request) -> Response {
//!         match req {
//!             // Push to the control thread's queue before anything else.
//!             Request::Estop => Response::message("e-stopped"),
//!             _ => Response::error("not in this example"),
//!         }
//!     }
//!
//!     fn telemetry(&self, _joint: Option<&str>) -> Result<Option<TelemetryLine>, String> {
//!         Ok(None)
//!     }
//! }
//!
//! let server = Server::bind(DEFAULT_SOCKET, DEFAULT_SOCKET_MODE, Some("ehsd".into()))?;
//! let shutdown = AtomicBool::new(false); // set from the SIGTERM handler
//! server.serve(Supervisor, &shutdown)?; // on its own non-real-time thread
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The socket is a convenience for operators, not a safety function: its `estop` is
//! executed as fast as the supervisor can forward it, but it does not replace the
//! hard-wired emergency stop.

mod client;
mod io;
mod protocol;
mod server;
mod status;

pub use client::{Client, ClientError, MAX_RESPONSE_BYTES, REPLY_TIMEOUT, send_estop};
pub use protocol::{
    DEFAULT_TELEMETRY_HZ, MAX_REQUEST_BYTES, MAX_TELEMETRY_HZ, MAX_UPLOAD_BYTES, Request,
    RequestError, Response, SCHEMA_VERSION, SchemaError, check_response_schema, is_csv_path,
};
pub use server::{
    Access, AccessError, BindError, CLIENT_TIMEOUT, Clock, DEFAULT_CONNECTIONS_PER_UID,
    ESTOP_GRACE, Handler, MAX_CONNECTIONS, MAX_TELEMETRY_STREAMS, MAX_TELEMETRY_STREAMS_PER_UID,
    OperatorGroup, Peer, QUIET_GRACE, Server, SocketLimits, SystemClock,
};
pub use status::{FaultInfo, JointStatus, Percentiles, Status, TelemetryLine, WarningInfo};

/// Where ehsd listens unless configured otherwise (`ehsctl --socket`, `EHSD_SOCKET`).
pub const DEFAULT_SOCKET: &str = "/run/ehsd/ehsd.sock";
/// The socket's default permission bits: owner and group may connect.
pub const DEFAULT_SOCKET_MODE: u32 = 0o660;

/// The e-stop socket of the control socket `socket`: `SOCKET.estop` beside it (e.g.
/// `/run/ehsd/ehsd.sock.estop`), a datagram socket that takes only `estop`, so that
/// nothing on the control socket can crowd an e-stop out ([`Server::bind`] creates
/// it, [`send_estop`] uses it).
pub fn estop_socket_path(socket: &std::path::Path) -> std::path::PathBuf {
    let mut name = socket.as_os_str().to_owned();
    name.push(".estop");
    name.into()
}
