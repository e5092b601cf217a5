//! Responses: `{"ok":true, ...payload}` or `{"ok":false,"error":"..."}`, each with the
//! protocol's `schema_version`.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::SCHEMA_VERSION;
use crate::status::Status;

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
    schema_version: u32,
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
            schema_version: SCHEMA_VERSION,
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
