//! The protocol's version: `schema_version` in requests and responses.

use serde_json::Value;

/// The version of the socket protocol this crate speaks. 1 was the protocol before it
/// carried a version (its lines have no `schema_version`); 2 added the version, the
/// trajectory upload and operator permissions; 3 reports the online estimates as the
/// one estimates type (`supply_pa` in Pa, `implausible` as `{"estimate", "ratio"}`); 4
/// lists every joint in `status` (`joints`) and acts on the exoskeleton as a whole.
pub const SCHEMA_VERSION: u32 = 4;

/// The field that carries the version.
pub(crate) const FIELD: &str = "schema_version";

/// A client and a daemon that speak different versions of the protocol.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SchemaError {
    /// The daemon's view: the request names another version.
    #[error(
        "the client speaks socket schema_version {client}, this ehsd speaks {SCHEMA_VERSION}: \
         use the ehsctl built with this ehsd"
    )]
    Client {
        /// The client's version.
        client: u64,
    },
    /// The client's view: the response names another version (None: it names none,
    /// the protocol before versions, 1).
    #[error(
        "ehsd speaks socket schema_version {}, this ehsctl speaks {SCHEMA_VERSION}: \
         use the ehsctl built with this ehsd",
        match .daemon { Some(v) => v.to_string(), None => "1 (it sends none)".to_owned() }
    )]
    Daemon {
        /// The daemon's version, if it sends one.
        daemon: Option<u64>,
    },
    /// The field is there but not a whole number.
    #[error("schema_version must be a whole number, got {0}")]
    NotANumber(String),
}

/// Removes `schema_version` from a request object and checks it; a request without one
/// (a hand-written line) is taken as this version.
pub(crate) fn take_request_schema(request: &mut Value) -> Result<(), SchemaError> {
    let Some(found) = request.as_object_mut().and_then(|o| o.remove(FIELD)) else {
        return Ok(());
    };
    match found.as_u64() {
        Some(v) if v == u64::from(SCHEMA_VERSION) => Ok(()),
        Some(client) => Err(SchemaError::Client { client }),
        None => Err(SchemaError::NotANumber(found.to_string())),
    }
}

/// Checks the `schema_version` of a response object: it must be this version.
pub fn check_response_schema(response: &Value) -> Result<(), SchemaError> {
    match response.get(FIELD) {
        None => Err(SchemaError::Daemon { daemon: None }),
        Some(found) => match found.as_u64() {
            Some(v) if v == u64::from(SCHEMA_VERSION) => Ok(()),
            Some(daemon) => Err(SchemaError::Daemon {
                daemon: Some(daemon),
            }),
            None => Err(SchemaError::NotANumber(found.to_string())),
        },
    }
}
