//! The wire protocol: one JSON object per line in each direction (see `docs/ehsctl.md`).
//!
//! * [`Request`]: what a client asks, parsed and validated by [`Request::from_line`].
//! * [`Response`]: the daemon's answer, `{"ok":true,...}` or `{"ok":false,"error":...}`.
//! * [`SCHEMA_VERSION`]: carried by every request `ehsctl` sends and every response, so
//!   that a mismatched client and daemon say so instead of misreading each other.

mod request;
mod response;
mod schema;
#[cfg(test)]
mod tests;

pub use request::{Request, RequestError, is_csv_path};
pub use response::Response;
pub use schema::{SCHEMA_VERSION, SchemaError, check_response_schema};

/// Longest request line the server accepts, in bytes, not counting its newline (an
/// [`Request::UploadTrajectory`] may have up to [`MAX_UPLOAD_BYTES`]).
pub const MAX_REQUEST_BYTES: usize = 4096;
/// Longest [`Request::UploadTrajectory`] line, bytes, not counting its newline.
pub const MAX_UPLOAD_BYTES: usize = 1 << 20;
/// Telemetry rate when the request names none, Hz.
pub const DEFAULT_TELEMETRY_HZ: u32 = 50;
/// Highest telemetry rate, Hz (the control rate).
pub const MAX_TELEMETRY_HZ: u32 = 1000;
