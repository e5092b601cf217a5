//! The wire protocol: one JSON object per line in each direction (see `docs/ehsctl.md`).

use std::path::Path;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::status::Status;

/// Longest request line the server accepts, in bytes, not counting its newline.
pub const MAX_REQUEST_BYTES: usize = 4096;
/// Telemetry rate when the request names none, Hz.
pub const DEFAULT_TELEMETRY_HZ: u32 = 50;
/// Highest telemetry rate, Hz (the control rate).
pub const MAX_TELEMETRY_HZ: u32 = 1000;
/// The built-in trajectory names; anything else must be a path ending in `.csv`.
const TRAJECTORY_NAMES: [&str; 3] = ["sine", "step", "gait"];

/// A request, tagged by `cmd`: `{"cmd":"status"}`, `{"cmd":"start","trajectory":"gait"}`.
/// Unknown commands and unknown fields are rejected. Parse lines with
/// [`Request::from_line`], which also validates the values.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "kebab-case", from = "WireRequest")]
pub enum Request {
    /// Report the daemon's state: answered with [`Response::Status`].
    Status,
    /// Arm: count valid sensor frames towards `armed` (from `disabled`).
    Arm,
    /// Start closed-loop control (from `armed`), first selecting `trajectory` if given.
    Start {
        /// `sine`, `step`, `gait` or an absolute path to a `.csv` file.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        trajectory: Option<String>,
    },
    /// Controlled (category 1) stop.
    Stop,
    /// Emergency stop: remove energy at once (category 0) and latch `e-stopped`.
    Estop,
    /// Clear a latched fault or e-stop (back to `disabled`, de-energised).
    Reset,
    /// Re-read the configuration file.
    Reload,
    /// Select the trajectory for the next `start`.
    Trajectory {
        /// `sine`, `step`, `gait` or an absolute path to a `.csv` file.
        name: String,
    },
    /// Stream [`TelemetryLine`](crate::TelemetryLine)s after the ok response until the client disconnects.
    Telemetry {
        /// Lines per second, 1 to [`MAX_TELEMETRY_HZ`]; [`DEFAULT_TELEMETRY_HZ`] if absent.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rate_hz: Option<u32>,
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
    },
    Telemetry {
        #[serde(default)]
        rate_hz: Option<u32>,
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
            WireRequest::Trajectory { name } => Self::Trajectory { name },
            WireRequest::Telemetry { rate_hz } => Self::Telemetry { rate_hz },
        }
    }
}

/// Why a request line was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    /// The line exceeds [`MAX_REQUEST_BYTES`].
    #[error("request longer than {MAX_REQUEST_BYTES} bytes")]
    TooLong,
    /// The line is not UTF-8.
    #[error("request is not valid UTF-8")]
    NotUtf8,
    /// The line is blank.
    #[error("empty request: expected one JSON object such as {{\"cmd\":\"status\"}}")]
    Empty,
    /// The line is not a known request (serde's reason).
    #[error("invalid request: {0}")]
    Json(String),
    /// A field's value is out of range.
    #[error("invalid request: {0}")]
    Invalid(String),
}

impl Request {
    /// Parses and validates one request line (without its newline; a trailing `\r` is
    /// ignored): JSON shape, telemetry rate and trajectory names.
    pub fn from_line(line: &[u8]) -> Result<Self, RequestError> {
        if line.len() > MAX_REQUEST_BYTES {
            return Err(RequestError::TooLong);
        }
        let text = std::str::from_utf8(line).map_err(|_| RequestError::NotUtf8)?;
        let text = text.trim();
        if text.is_empty() {
            return Err(RequestError::Empty);
        }
        let request: Self =
            serde_json::from_str(text).map_err(|e| RequestError::Json(e.to_string()))?;
        request.validate()?;
        Ok(request)
    }

    /// The telemetry rate this request asks for, Hz (None for other requests).
    pub fn telemetry_rate_hz(&self) -> Option<u32> {
        match self {
            Self::Telemetry { rate_hz } => Some(rate_hz.unwrap_or(DEFAULT_TELEMETRY_HZ)),
            _ => None,
        }
    }

    fn validate(&self) -> Result<(), RequestError> {
        match self {
            Self::Start {
                trajectory: Some(name),
            }
            | Self::Trajectory { name } => check_trajectory(name),
            Self::Telemetry {
                rate_hz: Some(rate),
            } if !(1..=MAX_TELEMETRY_HZ).contains(rate) => Err(RequestError::Invalid(format!(
                "rate_hz must be 1 to {MAX_TELEMETRY_HZ}, got {rate}"
            ))),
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

fn check_trajectory(name: &str) -> Result<(), RequestError> {
    if TRAJECTORY_NAMES.contains(&name) {
        Ok(())
    } else if is_csv_path(name) {
        if Path::new(name).is_absolute() {
            Ok(())
        } else {
            Err(RequestError::Invalid(format!(
                "trajectory file {name:?} must be an absolute path (the daemon runs in another directory)"
            )))
        }
    } else {
        Err(RequestError::Invalid(format!(
            "unknown trajectory {name:?}: expected sine, step, gait or a path to a .csv file"
        )))
    }
}

/// A response: `{"ok":true, ...payload}` or `{"ok":false,"error":"..."}`.
#[derive(Clone, Debug, PartialEq)]
pub enum Response {
    /// `{"ok":true}`, with an optional one-line `"message"` for the operator.
    Done {
        /// What happened, e.g. "arming: waiting for valid sensor frames".
        message: Option<String>,
    },
    /// `{"ok":true, ...}` with every [`Status`] field at the top level.
    Status(Box<Status>),
    /// `{"ok":true,"rate_hz":N}`: [`TelemetryLine`](crate::TelemetryLine)s follow, one per line.
    Telemetry {
        /// Lines per second.
        rate_hz: u32,
    },
    /// `{"ok":false,"error":"..."}`: the request was refused or failed.
    Error(String),
}

impl Response {
    /// `{"ok":true}`.
    pub fn done() -> Self {
        Self::Done { message: None }
    }

    /// `{"ok":true,"message":...}`.
    pub fn message(message: impl Into<String>) -> Self {
        Self::Done {
            message: Some(message.into()),
        }
    }

    /// `{"ok":false,"error":...}`.
    pub fn error(error: impl Into<String>) -> Self {
        Self::Error(error.into())
    }

    /// The answer to a status request.
    pub fn status(status: Status) -> Self {
        Self::Status(Box::new(status))
    }

    /// True unless this is an error.
    pub fn is_ok(&self) -> bool {
        !matches!(self, Self::Error(_))
    }
}

/// The flat wire form of a [`Response`], for serialising.
#[derive(Serialize)]
struct WireOut<'a> {
    ok: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    message: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    rate_hz: Option<u32>,
    #[serde(flatten)]
    status: Option<&'a Status>,
}

impl Serialize for Response {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut wire = WireOut {
            ok: self.is_ok(),
            error: None,
            message: None,
            rate_hz: None,
            status: None,
        };
        match self {
            Self::Done { message } => wire.message = message.as_deref(),
            Self::Status(status) => wire.status = Some(status),
            Self::Telemetry { rate_hz } => wire.rate_hz = Some(*rate_hz),
            Self::Error(error) => wire.error = Some(error),
        }
        wire.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Response {
    /// `ok` selects success or error; a success with `state` is a status, one with
    /// `rate_hz` starts telemetry, anything else is done. Unknown fields are ignored so
    /// that an older client can read a newer daemon's answers.
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let serde_json::Value::Object(map) = serde_json::Value::deserialize(deserializer)? else {
            return Err(D::Error::custom("a response must be a JSON object"));
        };
        let text = |key: &str| -> Result<Option<String>, D::Error> {
            match map.get(key) {
                None | Some(serde_json::Value::Null) => Ok(None),
                Some(serde_json::Value::String(s)) => Ok(Some(s.clone())),
                Some(_) => Err(D::Error::custom(format!("`{key}` must be a string"))),
            }
        };
        match map.get("ok") {
            Some(serde_json::Value::Bool(false)) => {
                let error = text("error")?.ok_or_else(|| D::Error::missing_field("error"))?;
                Ok(Self::Error(error))
            }
            Some(serde_json::Value::Bool(true)) => {
                if map.contains_key("state") {
                    let status = Status::deserialize(serde_json::Value::Object(map))
                        .map_err(D::Error::custom)?;
                    Ok(Self::status(status))
                } else if let Some(rate) = map.get("rate_hz") {
                    let rate_hz = rate
                        .as_u64()
                        .and_then(|r| u32::try_from(r).ok())
                        .ok_or_else(|| D::Error::custom("`rate_hz` must be an integer"))?;
                    Ok(Self::Telemetry { rate_hz })
                } else {
                    Ok(Self::Done {
                        message: text("message")?,
                    })
                }
            }
            Some(_) => Err(D::Error::custom("`ok` must be true or false")),
            None => Err(D::Error::missing_field("ok")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::status::{FaultInfo, OnlineEstimates, Summary, TelemetryLine, WarningInfo};

    fn summary(base: f64) -> Summary {
        Summary {
            p50: base,
            p99: base * 2.0,
            p999: base * 3.0,
            max: base * 4.0,
        }
    }

    fn status(fault: Option<FaultInfo>) -> Status {
        Status {
            state: "faulted".into(),
            fault,
            degraded: true,
            uptime_s: 12.5,
            cycles: 12_500,
            overruns: 3,
            trajectory: "/data/walk.csv".into(),
            config_path: "/etc/ehsd/ehsd.toml".into(),
            last_reload: Some("2025-01-02T03:04:05Z".into()),
            wakeup_latency_us: summary(10.0),
            exec_time_us: summary(20.0),
            theta_deg: 12.25,
            ref_deg: 12.5,
            current_ma: -3.75,
            divergence_deg: 0.5,
            estimates: OnlineEstimates {
                dead_time_s: 0.107,
                dead_time_at_limit: false,
                flow_gain_ratio: 0.8,
                supply_mpa: 11.0,
                inertia_kg_m2: 1.2,
                damping_nm_s_rad: 4.0,
                gravity_torque_nm: 23.5,
                external_torque_nm: 0.5,
                implausible: Some("supply pressure 1.510 of the model's".into()),
            },
            warnings: vec![WarningInfo {
                code: 201,
                kind: "DeadTimeOutsideBand".into(),
                message: "dead-time estimate 0.112 s".into(),
            }],
        }
    }

    fn velocity_fault(value: Option<f64>) -> FaultInfo {
        FaultInfo {
            code: 302,
            kind: "VelocityLimit".into(),
            category: 1,
            reason: "joint speed beyond its limit".into(),
            value,
        }
    }

    fn every_request() -> Vec<(Request, &'static str)> {
        vec![
            (Request::Status, r#"{"cmd":"status"}"#),
            (Request::Arm, r#"{"cmd":"arm"}"#),
            (Request::Start { trajectory: None }, r#"{"cmd":"start"}"#),
            (
                Request::Start {
                    trajectory: Some("gait".into()),
                },
                r#"{"cmd":"start","trajectory":"gait"}"#,
            ),
            (Request::Stop, r#"{"cmd":"stop"}"#),
            (Request::Estop, r#"{"cmd":"estop"}"#),
            (Request::Reset, r#"{"cmd":"reset"}"#),
            (Request::Reload, r#"{"cmd":"reload"}"#),
            (
                Request::Trajectory {
                    name: "/data/walk.csv".into(),
                },
                r#"{"cmd":"trajectory","name":"/data/walk.csv"}"#,
            ),
            (
                Request::Telemetry { rate_hz: None },
                r#"{"cmd":"telemetry"}"#,
            ),
            (
                Request::Telemetry { rate_hz: Some(200) },
                r#"{"cmd":"telemetry","rate_hz":200}"#,
            ),
        ]
    }

    #[test]
    fn every_request_round_trips_in_its_documented_form() {
        for (request, wire) in every_request() {
            let json = serde_json::to_string(&request).unwrap();
            assert_eq!(json, wire);
            assert_eq!(Request::from_line(wire.as_bytes()).unwrap(), request);
        }
    }

    #[test]
    fn every_response_round_trips() {
        let responses = [
            Response::done(),
            Response::message("arming: waiting for valid sensor frames"),
            Response::status(status(None)),
            Response::status(status(Some(velocity_fault(Some(4.5))))),
            Response::status(status(Some(velocity_fault(None)))),
            Response::Telemetry { rate_hz: 50 },
            Response::error("Arm refused while faulted: reset first"),
        ];
        for response in responses {
            let json = serde_json::to_string(&response).unwrap();
            let back: Response = serde_json::from_str(&json).unwrap();
            assert_eq!(back, response, "{json}");
        }
    }

    #[test]
    fn responses_have_the_documented_flat_form() {
        assert_eq!(
            serde_json::to_string(&Response::done()).unwrap(),
            r#"{"ok":true}"#
        );
        assert_eq!(
            serde_json::to_string(&Response::error("no")).unwrap(),
            r#"{"ok":false,"error":"no"}"#
        );
        assert_eq!(
            serde_json::to_string(&Response::Telemetry { rate_hz: 20 }).unwrap(),
            r#"{"ok":true,"rate_hz":20}"#
        );
        let json = serde_json::to_string(&Response::status(status(None))).unwrap();
        assert!(
            json.starts_with(r#"{"ok":true,"state":"faulted","fault":null,"degraded":true,"#),
            "{json}"
        );
        assert!(json.contains(r#""wakeup_latency_us":{"p50":10.0,"p99":20.0,"#));
    }

    #[test]
    fn telemetry_line_round_trips_and_nan_travels_as_null() {
        let line = TelemetryLine {
            t_s: 1.001,
            state: "running".into(),
            theta_deg: 10.0,
            ref_deg: 10.5,
            current_ma: 4.25,
            pl_mpa: 2.5,
            latency_us: 7.0,
            exec_us: 31.0,
            divergence_deg: -0.25,
            dead_time_est_s: 0.1,
        };
        let json = serde_json::to_string(&line).unwrap();
        assert_eq!(serde_json::from_str::<TelemetryLine>(&json).unwrap(), line);

        let unknown = TelemetryLine {
            theta_deg: f64::NAN,
            ..line
        };
        let json = serde_json::to_string(&unknown).unwrap();
        assert!(json.contains(r#""theta_deg":null"#), "{json}");
        let back: TelemetryLine = serde_json::from_str(&json).unwrap();
        assert!(back.theta_deg.is_nan());
        assert_eq!(back.ref_deg, 10.5);
    }

    #[test]
    fn a_status_with_nan_readings_and_a_nan_fault_value_parses() {
        let mut s = status(Some(velocity_fault(Some(f64::NAN))));
        s.theta_deg = f64::NAN;
        s.wakeup_latency_us.max = f64::INFINITY;
        let json = serde_json::to_string(&Response::status(s)).unwrap();
        let Response::Status(back) = serde_json::from_str(&json).unwrap() else {
            panic!("not a status: {json}");
        };
        assert!(back.theta_deg.is_nan());
        assert!(back.wakeup_latency_us.max.is_nan());
        assert_eq!(back.fault.unwrap().value, None);
    }

    #[test]
    fn an_older_daemons_status_without_estimates_parses() {
        let mut json = serde_json::to_value(Response::status(status(None))).unwrap();
        for key in ["divergence_deg", "estimates", "warnings"] {
            json.as_object_mut().unwrap().remove(key);
        }
        let Response::Status(back) = serde_json::from_value(json).unwrap() else {
            panic!("not a status");
        };
        assert!(back.divergence_deg.is_nan() && back.estimates.dead_time_s.is_nan());
        assert!(back.warnings.is_empty() && back.estimates.implausible.is_none());
    }

    #[test]
    fn newer_daemon_fields_are_ignored_by_the_client() {
        let json = r#"{"ok":true,"message":"armed","extra":1}"#;
        assert_eq!(
            serde_json::from_str::<Response>(json).unwrap(),
            Response::message("armed")
        );
    }

    #[test]
    fn malformed_responses_are_errors_not_guesses() {
        for bad in [
            "[]",
            r#"{"error":"x"}"#,
            r#"{"ok":"yes"}"#,
            r#"{"ok":false}"#,
            r#"{"ok":true,"state":"running"}"#,
            r#"{"ok":true,"rate_hz":-1}"#,
            r#"{"ok":true,"message":3}"#,
        ] {
            assert!(serde_json::from_str::<Response>(bad).is_err(), "{bad}");
        }
    }

    fn rejected(line: &[u8]) -> String {
        Request::from_line(line).unwrap_err().to_string()
    }

    #[test]
    fn bad_requests_are_rejected_with_clear_reasons() {
        assert!(rejected(b"{\"cmd\":").starts_with("invalid request: EOF while parsing"));
        assert!(rejected(br#"{"cmd":"launch"}"#).contains("unknown variant `launch`"));
        assert!(rejected(br#"{"cmd":"start","speed":3}"#).contains("unknown field `speed`"));
        assert!(rejected(br#"{"cmd":"status","x":1}"#).contains("unknown field `x`"));
        assert!(rejected(br#"{"name":"sine"}"#).contains("missing field `cmd`"));
        assert!(rejected(br#"{"cmd":"trajectory"}"#).contains("missing field `name`"));
        assert_eq!(rejected(b"\xff\xfe{}"), "request is not valid UTF-8");
        assert!(rejected(b"  \r").starts_with("empty request"));
        assert_eq!(
            rejected(&[b' '; MAX_REQUEST_BYTES + 1]),
            "request longer than 4096 bytes"
        );
        assert!(rejected(br#"{"cmd":"telemetry","rate_hz":-5}"#).contains("invalid value"));
    }

    #[test]
    fn field_values_are_validated() {
        assert_eq!(
            rejected(br#"{"cmd":"telemetry","rate_hz":0}"#),
            "invalid request: rate_hz must be 1 to 1000, got 0"
        );
        assert!(rejected(br#"{"cmd":"telemetry","rate_hz":1001}"#).contains("got 1001"));
        assert_eq!(
            Request::from_line(br#"{"cmd":"telemetry","rate_hz":1000}"#)
                .unwrap()
                .telemetry_rate_hz(),
            Some(1000)
        );
        assert_eq!(
            rejected(br#"{"cmd":"trajectory","name":"walk.csv"}"#),
            "invalid request: trajectory file \"walk.csv\" must be an absolute path (the daemon runs in another directory)"
        );
        assert_eq!(
            rejected(br#"{"cmd":"start","trajectory":"zigzag"}"#),
            "invalid request: unknown trajectory \"zigzag\": expected sine, step, gait or a path to a .csv file"
        );
        assert!(Request::from_line(br#"{"cmd":"trajectory","name":"/d/W.CSV"}"#).is_ok());
        assert!(Request::from_line(b"{\"cmd\":\"stop\"}\r").is_ok());
    }

    #[test]
    fn default_telemetry_rate() {
        let request = Request::Telemetry { rate_hz: None };
        assert_eq!(request.telemetry_rate_hz(), Some(DEFAULT_TELEMETRY_HZ));
        assert_eq!(Request::Status.telemetry_rate_hz(), None);
    }
}
