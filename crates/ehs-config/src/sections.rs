//! The daemon's own sections: `[bus]`, `[telemetry]`, `[daemon]`, common to every joint.

use ehs_invalid::Invalid;
use ehs_model::PlantParams;
use ehs_protocol::ProtocolConfig;
use serde::{Deserialize, Serialize};

/// Which bus the daemon talks to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The simulated joint node, in-process on a memory bus (no CAN needed).
    Sim,
    /// A SocketCAN interface (`interface`): the default, as `config/ehsd.toml` documents
    /// (a daemon on a real joint must not silently run a simulation instead).
    #[default]
    Socketcan,
}

/// Lowest `[bus] bitrate` accepted, bit/s (the lowest common CAN bitrate).
pub const MIN_BITRATE: u32 = 10_000;
/// Highest `[bus] bitrate` accepted, bit/s (classic CAN).
pub const MAX_BITRATE: u32 = 1_000_000;

/// `[bus]`: backend, bitrate and protocol, common to every joint.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusParams {
    /// `sim` or `socketcan`.
    pub backend: Backend,
    /// SocketCAN interface name, e.g. `can0` or `vcan0`: every joint's unless its
    /// `[[joint]]` table names another.
    pub interface: String,
    /// Bitrate of every interface, bit/s (10000 to 1000000): sets the bus load the
    /// configuration is checked against (`Config::bus_loads`), not the interface (which
    /// is configured outside ehsd, e.g. `ip link set can0 type can bitrate 1000000`).
    pub bitrate: u32,
    /// Protocol settings (`[bus.protocol]`); absent: the documented defaults with the
    /// rated current of `[plant]`.
    pub protocol: Option<ProtocolConfig>,
}

impl Default for BusParams {
    fn default() -> Self {
        Self {
            backend: Backend::default(),
            interface: "can0".into(),
            bitrate: MAX_BITRATE,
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

    /// Checks the interface name, the bitrate and the protocol.
    pub fn validate(&self, plant: &PlantParams) -> Result<(), Invalid> {
        if self.backend == Backend::Socketcan {
            check_interface(&self.interface)?;
        }
        if !(MIN_BITRATE..=MAX_BITRATE).contains(&self.bitrate) {
            return Err(Invalid::new(
                "bitrate",
                format!(
                    "must be in {MIN_BITRATE}..={MAX_BITRATE} bit/s (classic CAN), got {}",
                    self.bitrate
                ),
            ));
        }
        let protocol = self.protocol(plant);
        protocol.validate()?;
        if (protocol.rated_current_a - plant.rated_current).abs() > 1e-12 {
            return Err(Invalid::new(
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

/// Refuses a SocketCAN interface name the kernel would not have: reported as `interface`.
pub(crate) fn check_interface(name: &str) -> Result<(), Invalid> {
    if name.is_empty() || name.len() > 15 || name.contains(['/', ' ', '\0']) {
        return Err(Invalid::new(
            "interface",
            format!("'{name}' is not a valid interface name (1-15 characters, no '/' or spaces)"),
        ));
    }
    Ok(())
}

/// `[telemetry]`: where the drained telemetry goes.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetryParams {
    /// CSV file of every period (empty: none).
    pub csv_path: String,
    /// MCAP recording of the run (empty: none); `{start}` in the file name is the run's
    /// start time (UTC), so that every run keeps its own file.
    pub mcap_path: String,
    /// Live stream of the telemetry to PlotJuggler, `HOST:PORT` (empty: none). It is
    /// unauthenticated: a person's movement data in clear.
    pub stream_udp: String,
    /// Rate of the live stream (decimated on the run's clock), Hz.
    pub stream_hz: f64,
    /// Cap on the total size of the telemetry CSV, the MCAP recordings and the black
    /// boxes this daemon wrote, MB (0: no cap); the oldest finished ones go first.
    pub disk_cap_mb: f64,
    /// How long the disk cap keeps a black box after its fault, s (besides while the fault
    /// is latched).
    pub keep_fault_s: f64,
    /// Interval of the status line in the log, s.
    pub log_interval_s: f64,
    /// Capacity of the control thread's telemetry ring, records.
    pub ring_capacity: usize,
}

impl Default for TelemetryParams {
    fn default() -> Self {
        Self {
            csv_path: String::new(),
            mcap_path: String::new(),
            stream_udp: String::new(),
            stream_hz: 200.0,
            disk_cap_mb: 0.0,
            keep_fault_s: 604_800.0,
            log_interval_s: 1.0,
            ring_capacity: 16_384,
        }
    }
}

impl TelemetryParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), Invalid> {
        if !(self.log_interval_s.is_finite() && (0.05..=3600.0).contains(&self.log_interval_s)) {
            return Err(Invalid::new(
                "log_interval_s",
                format!("must be in [0.05, 3600] s, got {}", self.log_interval_s),
            ));
        }
        if !(1024..=1 << 22).contains(&self.ring_capacity) {
            return Err(Invalid::new(
                "ring_capacity",
                format!("must be in 1024..=4194304, got {}", self.ring_capacity),
            ));
        }
        if !(self.stream_hz.is_finite() && self.stream_hz > 0.0 && self.stream_hz <= 10_000.0) {
            return Err(Invalid::new(
                "stream_hz",
                format!("must be in (0, 10000] Hz, got {}", self.stream_hz),
            ));
        }
        if !self.stream_udp.is_empty() && !has_port(&self.stream_udp) {
            return Err(Invalid::new(
                "stream_udp",
                format!(
                    "must be HOST:PORT (or \"\" for none), got '{}'",
                    self.stream_udp
                ),
            ));
        }
        if !(self.disk_cap_mb.is_finite() && (0.0..=1e9).contains(&self.disk_cap_mb)) {
            return Err(Invalid::new(
                "disk_cap_mb",
                format!(
                    "must be in [0, 1e9] MB (0: no cap), got {}",
                    self.disk_cap_mb
                ),
            ));
        }
        if !(self.keep_fault_s.is_finite() && (0.0..=1e10).contains(&self.keep_fault_s)) {
            return Err(Invalid::new(
                "keep_fault_s",
                format!(
                    "must be in [0, 1e10] s (604800: 7 days), got {}",
                    self.keep_fault_s
                ),
            ));
        }
        let start = self.mcap_path.matches("{start}").count();
        let in_name = std::path::Path::new(&self.mcap_path)
            .file_name()
            .map_or(0, |n| n.to_string_lossy().matches("{start}").count());
        if start > 1 || start != in_name {
            return Err(Invalid::new(
                "mcap_path",
                "{start} may appear once, in the file name",
            ));
        }
        Ok(())
    }
}

/// `HOST:PORT` with a port number (the host is resolved when the stream opens).
fn has_port(target: &str) -> bool {
    target
        .rsplit_once(':')
        .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0))
}

/// `[daemon]`: the control socket.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonParams {
    /// Path of the `ehsctl` Unix socket (mode 0660).
    pub socket_path: String,
    /// Group owning the socket (empty: the daemon's group). Its members may connect:
    /// status, telemetry and estop.
    pub socket_group: String,
    /// Group whose members may also arm, start, stop, reset, reload and select or
    /// upload trajectories (empty: none; root and the daemon's own user always may).
    pub operator_group: String,
    /// Requests of one user the control socket runs at once; more wait their turn in
    /// arrival order (never refused; the e-stop has a socket of its own).
    pub socket_connections_per_uid: usize,
    /// How long a connection may go without a complete request before it is closed, s.
    pub socket_idle_timeout_s: f64,
    /// How long the control thread's heartbeat (bumped every period) may stand still before
    /// the supervisor ends the daemon, so that systemd restarts it disabled, s. The default
    /// suits a SCHED_FIFO control thread on a real-time kernel (100 periods at 1 kHz); a
    /// machine that stalls whole (a VM's host) needs more.
    pub control_stall_s: f64,
}

impl Default for DaemonParams {
    fn default() -> Self {
        Self {
            socket_path: "/run/ehsd/ehsd.sock".into(),
            socket_group: String::new(),
            operator_group: String::new(),
            socket_connections_per_uid: 8,
            socket_idle_timeout_s: 2.0,
            control_stall_s: 0.1,
        }
    }
}

impl DaemonParams {
    /// Checks the socket path and the socket's limits.
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.socket_path.is_empty() || self.socket_path.len() > 100 {
            return Err(Invalid::new(
                "socket_path",
                format!(
                    "must be 1-100 bytes (a Unix socket path), got {} bytes",
                    self.socket_path.len()
                ),
            ));
        }
        if !(1..=64).contains(&self.socket_connections_per_uid) {
            return Err(Invalid::new(
                "socket_connections_per_uid",
                format!("must be 1 to 64, got {}", self.socket_connections_per_uid),
            ));
        }
        let timeout = self.socket_idle_timeout_s;
        if !(timeout.is_finite() && (0.1..=60.0).contains(&timeout)) {
            return Err(Invalid::new(
                "socket_idle_timeout_s",
                format!("must be in [0.1, 60] s, got {timeout}"),
            ));
        }
        // At least two of the supervisor's 10 ms ticks; at most a minute.
        let stall = self.control_stall_s;
        if !(stall.is_finite() && (0.02..=60.0).contains(&stall)) {
            return Err(Invalid::new(
                "control_stall_s",
                format!("must be in [0.02, 60] s, got {stall}"),
            ));
        }
        Ok(())
    }
}
