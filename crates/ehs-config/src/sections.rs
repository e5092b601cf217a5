//! The daemon's own sections: `[bus]`, `[telemetry]`, `[daemon]`.

use ehs_model::PlantParams;
use ehs_protocol::ProtocolConfig;
use serde::Deserialize;

/// Which bus the daemon talks to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The simulated joint node, in-process on a memory bus (no CAN needed).
    Sim,
    /// A SocketCAN interface (`interface`): the default, as `config/ehsd.toml` documents
    /// (a daemon on a real joint must not silently run a simulation instead).
    #[default]
    Socketcan,
}

/// `[bus]`: backend and protocol.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusParams {
    /// `sim` or `socketcan`.
    pub backend: Backend,
    /// SocketCAN interface name, e.g. `can0` or `vcan0`.
    pub interface: String,
    /// Protocol settings (`[bus.protocol]`); absent: the documented defaults with the
    /// rated current of `[plant]`.
    pub protocol: Option<ProtocolConfig>,
}

impl Default for BusParams {
    fn default() -> Self {
        Self {
            backend: Backend::default(),
            interface: "can0".into(),
            protocol: None,
        }
    }
}

impl BusParams {
    /// The protocol settings in force.
    pub fn protocol(&self, plant: &PlantParams) -> ProtocolConfig {
        self.protocol
            .unwrap_or_else(|| ProtocolConfig::new(plant.rated_current))
    }

    /// Checks the interface name and the protocol.
    pub fn validate(&self, plant: &PlantParams) -> Result<(), (&'static str, String)> {
        if self.backend == Backend::Socketcan {
            let name = &self.interface;
            if name.is_empty() || name.len() > 15 || name.contains(['/', ' ', '\0']) {
                return Err((
                    "interface",
                    format!(
                        "'{name}' is not a valid interface name (1-15 characters, no '/' or spaces)"
                    ),
                ));
            }
        }
        let protocol = self.protocol(plant);
        protocol.validate().map_err(|e| (e.key, e.reason))?;
        if (protocol.rated_current_a - plant.rated_current).abs() > 1e-12 {
            return Err((
                "protocol.rated_current_a",
                format!(
                    "must equal [plant] rated_current ({} A), got {} A",
                    plant.rated_current, protocol.rated_current_a
                ),
            ));
        }
        Ok(())
    }
}

/// `[telemetry]`: where the drained telemetry goes.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetryParams {
    /// CSV file of every period (empty: none).
    pub csv_path: String,
    /// Interval of the status line in the log, s.
    pub log_interval_s: f64,
    /// Capacity of the control thread's telemetry ring, records.
    pub ring_capacity: usize,
}

impl Default for TelemetryParams {
    fn default() -> Self {
        Self {
            csv_path: String::new(),
            log_interval_s: 1.0,
            ring_capacity: 16_384,
        }
    }
}

impl TelemetryParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.log_interval_s.is_finite() && (0.05..=3600.0).contains(&self.log_interval_s)) {
            return Err((
                "log_interval_s",
                format!("must be in [0.05, 3600] s, got {}", self.log_interval_s),
            ));
        }
        if !(1024..=1 << 22).contains(&self.ring_capacity) {
            return Err((
                "ring_capacity",
                format!("must be in 1024..=4194304, got {}", self.ring_capacity),
            ));
        }
        Ok(())
    }
}

/// `[daemon]`: the control socket.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonParams {
    /// Path of the `ehsctl` Unix socket (mode 0660).
    pub socket_path: String,
    /// Group owning the socket (empty: the daemon's group).
    pub socket_group: String,
}

impl Default for DaemonParams {
    fn default() -> Self {
        Self {
            socket_path: "/run/ehsd/ehsd.sock".into(),
            socket_group: String::new(),
        }
    }
}

impl DaemonParams {
    /// Checks the socket path.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.socket_path.is_empty() || self.socket_path.len() > 100 {
            return Err((
                "socket_path",
                format!(
                    "must be 1-100 bytes (a Unix socket path), got {} bytes",
                    self.socket_path.len()
                ),
            ));
        }
        Ok(())
    }
}
