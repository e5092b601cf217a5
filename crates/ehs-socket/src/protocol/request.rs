//! Requests: the wire enum (also `ehsctl`'s command line), parsed and validated.

use std::path::Path;

use ehs_trajectory::TrajectorySpec;
use serde::{Deserialize, Serialize};

use super::schema::{self, SchemaError};
use super::{DEFAULT_TELEMETRY_HZ, MAX_REQUEST_BYTES, MAX_TELEMETRY_HZ, MAX_UPLOAD_BYTES};

/// Longest name of an uploaded trajectory, bytes.
const MAX_NAME_BYTES: usize = 1024;

/// A request, tagged by `cmd`: `{"cmd":"status"}`, `{"cmd":"start","trajectory":"gait"}`.
/// Unknown commands and unknown fields are rejected. Parse lines with
/// [`Request::from_line`], which also validates the values. The same enum is
/// `ehsctl`'s command line (its doc comments are the help texts).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, clap::Subcommand)]
#[serde(tag = "cmd", rename_all = "kebab-case", from = "WireRequest")]
pub enum Request {
    /// Show the safety state, latched fault, timing, joint readings and estimates.
    Status,
    /// Arm: count valid sensor frames towards armed (from disabled).
    Arm,
    /// Start closed-loop control (from armed), first selecting a trajectory if given.
    Start {
        /// Trajectory to select first: sine, step, gait or excitation (on the wire), or a
        /// .csv file (ehsctl uploads it first).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        #[arg(value_name = "TRAJECTORY")]
        trajectory: Option<String>,
    },
    /// Controlled (category 1) stop.
    Stop,
    /// Emergency stop: remove energy at once (category 0) and latch e-stopped.
    Estop,
    /// Clear a latched fault or e-stop (back to disabled, de-energised).
    Reset,
    /// Re-read the daemon's configuration file.
    Reload,
    /// Select the trajectory for the next start.
    Trajectory {
        /// sine, step, gait or excitation (on the wire), or a .csv file (ehsctl uploads
        /// it).
        #[arg(value_name = "NAME|FILE")]
        name: String,
        /// The joint it is for (its `[[joint]] name`): needed for a CSV file when the
        /// daemon drives several joints; a built-in trajectory without it is every
        /// joint's (each at its own `phase_offset`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        #[arg(long, value_name = "NAME")]
        joint: Option<String>,
    },
    /// Stream telemetry samples until interrupted (or --count lines).
    Telemetry {
        /// Samples per second, 1 to 1000 (50 if not given).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        #[arg(
            long = "rate",
            value_name = "HZ",
            value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_TELEMETRY_HZ))
        )]
        rate_hz: Option<u32>,
        /// The joint whose samples are streamed (its `[[joint]] name`); needed when the
        /// daemon drives several joints.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        #[arg(long, value_name = "NAME")]
        joint: Option<String>,
    },
    /// Select a trajectory from CSV samples the client read (what `ehsctl trajectory
    /// FILE.csv` sends): the daemon builds it with the checks of a configured file.
    #[command(skip)]
    UploadTrajectory {
        /// The file as the client names it, for messages and `status`.
        name: String,
        /// The file's text: a `time_s,angle_rad` header and rows.
        csv: String,
        /// The joint it is for (needed when the daemon drives several joints).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        joint: Option<String>,
    },
}

/// The deserialising form of [`Request`]: serde ignores unknown fields next to the tag
/// of a unit variant even with `deny_unknown_fields`, but rejects them in an empty
/// struct variant.
#[derive(Deserialize)]
#[serde(tag = "cmd", rename_all = "kebab-case", deny_unknown_fields)]
enum WireRequest {
    Status {},
    Arm {},
    Start {
        #[serde(default)]
        trajectory: Option<String>,
    },
    Stop {},
    Estop {},
    Reset {},
    Reload {},
    Trajectory {
        name: String,
        #[serde(default)]
        joint: Option<String>,
    },
    Telemetry {
        #[serde(default)]
        rate_hz: Option<u32>,
        #[serde(default)]
        joint: Option<String>,
    },
    UploadTrajectory {
        name: String,
        csv: String,
        #[serde(default)]
        joint: Option<String>,
    },
}

impl From<WireRequest> for Request {
    fn from(wire: WireRequest) -> Self {
        match wire {
            WireRequest::Status {} => Self::Status,
            WireRequest::Arm {} => Self::Arm,
            WireRequest::Start { trajectory } => Self::Start { trajectory },
            WireRequest::Stop {} => Self::Stop,
            WireRequest::Estop {} => Self::Estop,
            WireRequest::Reset {} => Self::Reset,
            WireRequest::Reload {} => Self::Reload,
            WireRequest::Trajectory { name, joint } => Self::Trajectory { name, joint },
            WireRequest::Telemetry { rate_hz, joint } => Self::Telemetry { rate_hz, joint },
            WireRequest::UploadTrajectory { name, csv, joint } => {
                Self::UploadTrajectory { name, csv, joint }
            }
        }
    }
}

/// Why a request line was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    /// The line exceeds [`MAX_REQUEST_BYTES`] ([`MAX_UPLOAD_BYTES`] for an upload).
    #[error(
        "request longer than {MAX_REQUEST_BYTES} bytes (an upload-trajectory: {MAX_UPLOAD_BYTES})"
    )]
    TooLong,
    /// The line is not UTF-8.
    #[error("request is not valid UTF-8")]
    NotUtf8,
    /// The line is blank.
    #[error("empty request: expected one JSON object such as {{\"cmd\":\"status\"}}")]
    Empty,
    /// The client speaks another version of the protocol.
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// The line is not a known request (serde's reason).
    #[error("invalid request: {0}")]
    Json(String),
    /// A field's value is out of range.
    #[error("invalid request: {0}")]
    Invalid(String),
}

impl Request {
    /// Parses and validates one request line (without its newline; a trailing `\r` is
    /// ignored): its `schema_version` if it has one, the JSON shape, the line's length
    /// for its kind, the telemetry rate and trajectory names.
    pub fn from_line(line: &[u8]) -> Result<Self, RequestError> {
        let long = line.len() > MAX_REQUEST_BYTES;
        if line.len() > MAX_UPLOAD_BYTES {
            return Err(RequestError::TooLong);
        }
        let request = match Self::parse(line) {
            Ok(request @ Self::UploadTrajectory { .. }) => request,
            Ok(_) | Err(_) if long => return Err(RequestError::TooLong),
            parsed => parsed?,
        };
        request.validate()?;
        Ok(request)
    }

    /// The request a line names, its values not yet validated.
    fn parse(line: &[u8]) -> Result<Self, RequestError> {
        let text = std::str::from_utf8(line).map_err(|_| RequestError::NotUtf8)?;
        let text = text.trim();
        if text.is_empty() {
            return Err(RequestError::Empty);
        }
        let mut value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| RequestError::Json(e.to_string()))?;
        schema::take_request_schema(&mut value)?;
        Self::deserialize(value).map_err(|e| RequestError::Json(e.to_string()))
    }

    /// The `cmd` of this request, e.g. `upload-trajectory`.
    pub fn cmd(&self) -> &'static str {
        match self {
            Self::Status => "status",
            Self::Arm => "arm",
            Self::Start { .. } => "start",
            Self::Stop => "stop",
            Self::Estop => "estop",
            Self::Reset => "reset",
            Self::Reload => "reload",
            Self::Trajectory { .. } => "trajectory",
            Self::Telemetry { .. } => "telemetry",
            Self::UploadTrajectory { .. } => "upload-trajectory",
        }
    }

    /// True for the commands that change what the joint does and are reserved for
    /// operators: arm, start, stop, reset, reload, trajectory and upload-trajectory.
    /// Status, telemetry and estop are for anyone who may connect.
    pub fn needs_operator(&self) -> bool {
        !matches!(self, Self::Status | Self::Telemetry { .. } | Self::Estop)
    }

    /// The telemetry rate this request asks for, Hz (None for other requests).
    pub fn telemetry_rate_hz(&self) -> Option<u32> {
        match self {
            Self::Telemetry { rate_hz, .. } => Some(rate_hz.unwrap_or(DEFAULT_TELEMETRY_HZ)),
            _ => None,
        }
    }

    /// The joint a telemetry stream asks for (`None`: not named).
    pub fn telemetry_joint(&self) -> Option<&str> {
        match self {
            Self::Telemetry { joint, .. } => joint.as_deref(),
            _ => None,
        }
    }

    fn validate(&self) -> Result<(), RequestError> {
        match self {
            Self::Start {
                trajectory: Some(name),
            }
            | Self::Trajectory { name, .. } => check_trajectory_name(name),
            Self::Telemetry {
                rate_hz: Some(rate),
                ..
            } if !(1..=MAX_TELEMETRY_HZ).contains(rate) => Err(RequestError::Invalid(format!(
                "rate_hz must be 1 to {MAX_TELEMETRY_HZ}, got {rate}"
            ))),
            Self::UploadTrajectory { name, .. } => check_upload_name(name),
            _ => Ok(()),
        }
    }
}

/// True if `name` is meant as a CSV file (its extension is `.csv`, any case).
pub fn is_csv_path(name: &str) -> bool {
    Path::new(name)
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
}

/// A built-in trajectory, as the daemon's own parser knows them; never a file.
fn check_trajectory_name(name: &str) -> Result<(), RequestError> {
    match name.parse::<TrajectorySpec>() {
        Ok(TrajectorySpec::Csv(_)) => Err(RequestError::Invalid(format!(
            "trajectory {name:?} is a file: ehsd opens no file a client names; send its \
             samples instead (`ehsctl trajectory FILE.csv` uploads them as upload-trajectory)"
        ))),
        Ok(_) => Ok(()),
        Err(e) => Err(RequestError::Invalid(e.to_string())),
    }
}

/// An upload's name is a label: one printable line of bounded length.
fn check_upload_name(name: &str) -> Result<(), RequestError> {
    if name.is_empty() || name.len() > MAX_NAME_BYTES || name.chars().any(char::is_control) {
        return Err(RequestError::Invalid(format!(
            "upload-trajectory name must be 1 to {MAX_NAME_BYTES} bytes without control \
             characters"
        )));
    }
    Ok(())
}
