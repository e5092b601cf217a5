//! The ehsd configuration file: its sections, their validation, and errors that name the
//! file, the line and the reason.
//!
//! Parsing is strict: unknown keys, wrong types and out-of-range or non-finite values
//! are rejected. Every section has documented defaults, so a file need only name what it
//! changes.

use std::fmt;
use std::path::{Path, PathBuf};

use ehs_control::ControllerParams;
pub use ehs_invalid::Invalid;
use ehs_model::PlantParams;
use ehs_protocol::ProtocolConfig;
use ehs_rt::RtConfig;
use ehs_safety::{LimitsParams, SafetyParams};
use ehs_trajectory::{PathLimit, PathLimits, ReferenceParams};
use serde::{Deserialize, Serialize};

mod bus_load;
mod file;
mod joint;
mod locate;
pub mod reload;
mod sections;
mod sim;

pub use bus_load::{BITS_PER_FRAME, BusLoad, LOAD_MAX, LOAD_WARNING};
pub use ehs_model::Mounting;
use file::read_config_file;
use joint::JointTable;
pub use joint::{IMPLICIT_JOINT, JointConfig, MAX_JOINTS, MAX_NAME_LEN};
use locate::{joint_at, line_col, locate};
pub use sections::{Backend, BusParams, DaemonParams, MAX_BITRATE, MIN_BITRATE, TelemetryParams};
pub use sim::SimParams;

/// The whole configuration.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Nominal plant parameters (the predictor's model; the simulated plant's too).
    pub plant: PlantParams,
    /// Control law, gains, predictor and estimator.
    pub controller: ControllerParams,
    /// Reference trajectory.
    pub reference: ReferenceParams,
    /// CAN backend and protocol.
    pub bus: BusParams,
    /// Trip limits, soft band and current limiter.
    pub limits: LimitsParams,
    /// Safety monitoring.
    pub safety: SafetyParams,
    /// Real-time settings of the control thread.
    pub realtime: RtConfig,
    /// Telemetry outputs.
    pub telemetry: TelemetryParams,
    /// Control socket and daemon settings.
    pub daemon: DaemonParams,
    /// The sim backend's joint: a plant file, valve faults.
    pub sim: SimParams,
    /// The `[[joint]]` tables as written (none: one joint, [`IMPLICIT_JOINT`]).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    joint: Vec<JointTable>,
    /// The joints, resolved when loaded ([`Config::joints`]).
    #[serde(skip)]
    joints: Vec<JointConfig>,
}

impl Default for Config {
    /// The documented defaults: one joint, [`IMPLICIT_JOINT`].
    fn default() -> Self {
        let mut config = Self {
            plant: PlantParams::default(),
            controller: ControllerParams::default(),
            reference: ReferenceParams::default(),
            bus: BusParams::default(),
            limits: LimitsParams::default(),
            safety: SafetyParams::default(),
            realtime: RtConfig::default(),
            telemetry: TelemetryParams::default(),
            daemon: DaemonParams::default(),
            sim: SimParams::default(),
            joint: Vec::new(),
            joints: Vec::new(),
        };
        config.joints = vec![config.implicit_joint()];
        config
    }
}

/// A configuration that could not be loaded: where and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct ConfigError {
    /// The file (or `<string>`).
    pub path: PathBuf,
    /// 1-based line and column, where known.
    pub location: Option<(usize, usize)>,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.location {
            Some((line, col)) => write!(f, "{}:{line}:{col}: {}", self.path.display(), self.reason),
            None => write!(f, "{}: {}", self.path.display(), self.reason),
        }
    }
}

/// A section of the configuration that failed validation: which, and what in it
/// (displayed as `[section] key: reason`).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("[{section}] {invalid}")]
pub struct SectionInvalid {
    /// The section, e.g. `plant` or `telemetry`.
    pub section: &'static str,
    /// The key within it and why.
    pub invalid: Invalid,
}

/// Puts an [`Invalid`] of `section` in its section.
pub(crate) fn in_section(section: &'static str) -> impl Fn(Invalid) -> SectionInvalid {
    move |invalid| SectionInvalid { section, invalid }
}

impl Config {
    /// Reads and validates the file at `path`, which must be a regular file (a FIFO,
    /// device or directory is refused without blocking).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with_text(path).map(|(config, _)| config)
    }

    /// [`Config::load`], with the file's text as read (for its checksum: the text that
    /// was validated, not a later version of the file).
    pub fn load_with_text(path: &Path) -> Result<(Self, String), ConfigError> {
        let text = read_config_file(path).map_err(|reason| ConfigError {
            path: path.to_owned(),
            location: None,
            reason,
        })?;
        Ok((Self::parse(&text, path)?, text))
    }

    /// Parses and validates `text`, resolves its joints and reads the `[sim] plant_file`s
    /// it names (relative to the working directory); `origin` names `text` in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let mut config = Self::parse_unresolved(text, origin)?;
        config.resolve_in(text, origin)?;
        Ok(config)
    }

    /// Parses and validates `text` without reading the files it names (a plant file's
    /// own `[sim] plant_file` is not followed).
    fn parse_unresolved(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| {
            let start = e.span().map(|s| s.start);
            let message = e.message().trim();
            let joint = start.and_then(|s| joint_at(text, s));
            ConfigError {
                path: origin.to_owned(),
                location: start.map(|s| line_col(text, s)),
                reason: joint.map_or_else(
                    || message.to_owned(),
                    |name| format!("[joint \"{name}\"] {message}"),
                ),
            }
        })?;
        config.validate().map_err(|e| ConfigError {
            path: origin.to_owned(),
            location: locate(text, e.section, e.invalid.key),
            reason: e.to_string(),
        })?;
        Ok(config)
    }

    /// Checks every section; on failure returns the section and what in it is invalid.
    pub fn validate(&self) -> Result<(), SectionInvalid> {
        self.plant.validate().map_err(in_section("plant"))?;
        self.controller
            .validate()
            .map_err(in_section("controller"))?;
        self.reference.validate().map_err(in_section("reference"))?;
        self.bus.validate(&self.plant).map_err(in_section("bus"))?;
        self.limits.validate().map_err(in_section("limits"))?;
        self.safety.validate().map_err(in_section("safety"))?;
        self.realtime.validate().map_err(in_section("realtime"))?;
        if self.realtime.period_s != self.controller.period_s {
            return Err(in_section("realtime")(Invalid::new(
                "period_s",
                format!(
                    "must equal [controller] period_s ({} s), got {} s",
                    self.controller.period_s, self.realtime.period_s
                ),
            )));
        }
        check_current_max(&self.limits, &self.plant)?;
        self.telemetry.validate().map_err(in_section("telemetry"))?;
        self.daemon.validate().map_err(in_section("daemon"))?;
        self.sim
            .validate(self.bus.backend)
            .map_err(in_section("sim"))?;
        check_dead_time_band(&self.controller, &self.safety)
    }

    /// The joints, in configuration order (never empty once loaded): the `[[joint]]`
    /// tables resolved against the top-level sections, or one joint [`IMPLICIT_JOINT`].
    pub fn joints(&self) -> &[JointConfig] {
        &self.joints
    }

    /// The configuration as `joint` sees it: `[plant]`, `[limits]`, `[controller]`,
    /// `[reference]` and `[sim]` are the joint's resolved sections, and it is the only
    /// joint of [`joints`](Self::joints). Whatever takes one joint's sections (building
    /// and checking its trajectory, the gains check, its record, its sinks' rows) reads
    /// this view; the common sections are the same.
    pub fn joint_view(&self, joint: &JointConfig) -> Config {
        Config {
            plant: joint.plant.clone(),
            limits: joint.limits,
            controller: joint.controller.clone(),
            reference: joint.reference.clone(),
            sim: joint.sim.clone(),
            joints: vec![joint.clone()],
            ..self.clone()
        }
    }

    /// The protocol settings of `joint`'s link: [`Config::protocol`] for its node id
    /// ([`ProtocolConfig::for_node`]); fails only for a joint not checked by loading
    /// (a node id outside 1..=4, or CAN IDs beyond 11 bits).
    pub fn protocol_for(&self, joint: &JointConfig) -> Result<ProtocolConfig, Invalid> {
        self.protocol().for_node(joint.node_id)
    }

    /// The protocol settings: `[bus.protocol]`, or the defaults with the rated current
    /// of `[plant]`.
    pub fn protocol(&self) -> ProtocolConfig {
        self.bus.protocol(&self.plant)
    }

    /// What a loaded trajectory may demand of this joint: the `[limits]` soft band and
    /// speed trip, and the trajectory crate's own acceleration and duration caps
    /// ([`PathLimits::default`]).
    pub fn path_limits(&self) -> PathLimits {
        PathLimits {
            velocity_max_rad_s: self.limits.velocity_max_rad_s,
            angle_min_rad: self.limits.angle_soft_min_deg.to_radians(),
            angle_max_rad: self.limits.angle_soft_max_deg.to_radians(),
            ..PathLimits::default()
        }
    }

    /// Where a limit of [`Self::path_limits`] comes from, for messages: its `[limits]`
    /// key, or the trajectory crate's acceleration cap (not configurable).
    pub fn path_limit_name(limit: PathLimit) -> &'static str {
        match limit {
            PathLimit::AngleMin => "[limits] angle_soft_min_deg",
            PathLimit::AngleMax => "[limits] angle_soft_max_deg",
            PathLimit::Velocity => "[limits] velocity_max_rad_s",
            PathLimit::Acceleration => "the path acceleration cap",
        }
    }
}

/// `[limits] current_max_a` within `[plant] current_limit`.
pub(crate) fn check_current_max(
    limits: &LimitsParams,
    plant: &PlantParams,
) -> Result<(), SectionInvalid> {
    if limits.current_max_a > plant.current_limit {
        return Err(in_section("limits")(Invalid::new(
            "current_max_a",
            format!(
                "must not exceed [plant] current_limit ({} A), got {} A",
                plant.current_limit, limits.current_max_a
            ),
        )));
    }
    Ok(())
}

/// `[safety] dead_time_band_s` below the adaptation's dead time search span.
pub(crate) fn check_dead_time_band(
    controller: &ControllerParams,
    safety: &SafetyParams,
) -> Result<(), SectionInvalid> {
    let adaptation = &controller.adaptation;
    if adaptation.enabled && safety.dead_time_band_s >= adaptation.dead_time_search_s {
        return Err(in_section("safety")(Invalid::new(
            "dead_time_band_s",
            format!(
                "must be below [controller.adaptation] dead_time_search_s ({} s: the \
                 estimate never leaves a band as wide as its search), got {} s",
                adaptation.dead_time_search_s, safety.dead_time_band_s
            ),
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("test.toml"))
    }

    #[test]
    fn empty_file_gives_the_defaults() {
        assert_eq!(parse("").unwrap(), Config::default());
    }

    #[test]
    fn unknown_keys_are_rejected_with_line() {
        let e = parse("[plant]\nJ = 1.0\nbeta = 7e8\n").unwrap_err();
        assert_eq!(e.location.map(|l| l.0), Some(3), "{e}");
        assert!(e.reason.contains("unknown field `beta`"), "{e}");
        assert!(e.to_string().starts_with("test.toml:3:"), "{e}");
    }

    #[test]
    fn unknown_sections_are_rejected() {
        let e = parse("[plantt]\nJ = 1.0\n").unwrap_err();
        assert!(e.reason.contains("plantt"), "{e}");
        assert_eq!(e.location.map(|l| l.0), Some(1));
    }

    #[test]
    fn out_of_range_values_name_file_line_and_reason() {
        let e = parse("[plant]\nJ = 1.0\n\nbeta_e = -7e8\n").unwrap_err();
        assert_eq!(e.location, Some((4, 10)), "{e}");
        assert!(e.reason.contains("[plant] beta_e"), "{e}");
        assert!(e.reason.contains("-7e8"), "{e}");
    }

    #[test]
    fn non_finite_values_are_rejected() {
        for v in ["nan", "inf", "-inf"] {
            let e = parse(&format!("[controller.smc]\nK = {v}\n")).unwrap_err();
            assert_eq!(e.location.map(|l| l.0), Some(2), "{e}");
            assert!(e.reason.contains("smc.K"), "{e}");
        }
    }

    #[test]
    fn wrong_types_are_rejected_with_line() {
        let e = parse("[controller]\nkind = \"lqr\"\n").unwrap_err();
        assert_eq!(e.location.map(|l| l.0), Some(2), "{e}");
        let e = parse("[plant]\nJ = \"heavy\"\n").unwrap_err();
        assert_eq!(e.location.map(|l| l.0), Some(2), "{e}");
    }

    #[test]
    fn syntax_errors_have_a_line() {
        let e = parse("[plant]\nJ = = 1\n").unwrap_err();
        assert_eq!(e.location.map(|l| l.0), Some(2), "{e}");
    }

    #[test]
    fn missing_file_is_a_clear_error() {
        let e = Config::load(Path::new("/nonexistent/ehsd.toml")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/ehsd.toml: cannot read"),
            "{e}"
        );
    }

    #[test]
    fn the_telemetry_sinks_are_off_by_default_and_checked_with_their_keys() {
        let t = Config::default().telemetry;
        assert!(t.mcap_path.is_empty() && t.stream_udp.is_empty());
        assert_eq!((t.stream_hz, t.disk_cap_mb), (200.0, 0.0));
        assert_eq!(t.keep_fault_s, 604_800.0);
        let ok = parse(
            "[telemetry]\nmcap_path = \"/var/log/ehsd/ehsd-{start}.mcap\"\nstream_udp = \"[::1]:9870\"\nstream_hz = 50\ndisk_cap_mb = 500\nkeep_fault_s = 0\n",
        )
        .unwrap();
        assert_eq!(ok.telemetry.stream_udp, "[::1]:9870");
        assert_eq!(ok.telemetry.keep_fault_s, 0.0);
        for (text, key) in [
            ("stream_hz = 0", "stream_hz"),
            ("stream_hz = 20000", "stream_hz"),
            ("stream_udp = \"localhost\"", "stream_udp"),
            ("stream_udp = \":9870\"", "stream_udp"),
            ("stream_udp = \"host:0\"", "stream_udp"),
            ("disk_cap_mb = -1", "disk_cap_mb"),
            ("keep_fault_s = -1", "keep_fault_s"),
            ("keep_fault_s = nan", "keep_fault_s"),
            ("keep_fault_s = 1e300", "keep_fault_s"),
            ("mcap_path = \"/var/{start}/run.mcap\"", "mcap_path"),
            ("mcap_path = \"{start}-{start}.mcap\"", "mcap_path"),
        ] {
            let e = parse(&format!("[telemetry]\n{text}\n")).unwrap_err();
            assert!(
                e.reason.contains(&format!("[telemetry] {key}")),
                "{text}: {e}"
            );
            assert_eq!(e.location.map(|l| l.0), Some(2), "{text}: {e}");
        }
    }

    #[test]
    fn daemon_sections_are_checked_with_their_keys() {
        let e = parse("[realtime]\npriority = 0\n").unwrap_err();
        assert!(e.reason.contains("[realtime] priority"), "{e}");
        assert_eq!(e.location.map(|l| l.0), Some(2));
        let e = parse("[realtime]\nperiod_s = 0.002\n").unwrap_err();
        assert!(e.reason.contains("must equal [controller] period_s"), "{e}");
        let e = parse("[limits]\nangle_hard_max_deg = 10.0\n").unwrap_err();
        assert!(e.reason.contains("[limits] angle_hard_max_deg"), "{e}");
        let e = parse("[bus]\nbackend = \"socketcan\"\ninterface = \"\"\n").unwrap_err();
        assert!(e.reason.contains("[bus] interface"), "{e}");
        let e = parse("[bus]\nbackend = \"ethercat\"\n").unwrap_err();
        assert_eq!(e.location.map(|l| l.0), Some(2), "{e}");
        let e = parse("[safety]\nramp_s = nan\n").unwrap_err();
        assert!(e.reason.contains("[safety] ramp_s"), "{e}");
    }

    #[test]
    fn the_socket_limits_are_checked() {
        let e = parse("[daemon]\nsocket_connections_per_uid = 0\n").unwrap_err();
        assert_eq!(
            e.reason,
            "[daemon] socket_connections_per_uid: must be 1 to 64, got 0"
        );
        assert_eq!(e.location.map(|l| l.0), Some(2));
        let e = parse("[daemon]\nsocket_idle_timeout_s = 0.01\n").unwrap_err();
        assert_eq!(
            e.reason,
            "[daemon] socket_idle_timeout_s: must be in [0.1, 60] s, got 0.01"
        );
        let c = parse("[daemon]\noperator_group = \"ehsd-operator\"\n").unwrap();
        assert_eq!(c.daemon.operator_group, "ehsd-operator");
        assert_eq!(c.daemon.socket_connections_per_uid, 8);
    }

    #[test]
    fn the_control_stall_is_a_checked_key_with_the_real_time_default() {
        assert_eq!(parse("").unwrap().daemon.control_stall_s, 0.1);
        let c = parse("[daemon]\ncontrol_stall_s = 0.5\n").unwrap();
        assert_eq!(c.daemon.control_stall_s, 0.5);
        for bad in ["0.01", "61.0", "nan", "-1.0"] {
            let e = parse(&format!("[daemon]\ncontrol_stall_s = {bad}\n")).unwrap_err();
            assert_eq!(
                e.reason,
                format!(
                    "[daemon] control_stall_s: must be in [0.02, 60] s, got {}",
                    bad.parse::<f64>().unwrap()
                ),
                "{e}"
            );
            assert_eq!(e.location.map(|l| l.0), Some(2), "{e}");
        }
    }

    #[test]
    fn protocol_defaults_take_the_plants_rated_current() {
        let c = parse("[plant]\nrated_current = 0.02\ncurrent_limit = 0.02\n").unwrap();
        assert_eq!(c.protocol().rated_current_a, 0.02);
        let e = parse("[bus.protocol]\nrated_current_a = 0.015\n").unwrap_err();
        assert!(e.reason.contains("must equal [plant] rated_current"), "{e}");
        assert_eq!(e.location.map(|l| l.0), Some(2));
    }

    #[test]
    fn the_sim_config_is_valid() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml");
        let c = Config::load(&path).unwrap();
        assert_eq!(c.bus.backend, Backend::Sim);
        assert_eq!(c.plant.dead_time_s, 0.1);
    }

    #[test]
    fn the_shipped_config_documents_exactly_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ehsd.toml");
        let shipped = std::fs::read_to_string(&path).unwrap();
        let empty = parse("").unwrap();
        assert_eq!(empty.bus.backend, Backend::Socketcan);
        // Every value it writes is the default ...
        assert_eq!(Config::load(&path).unwrap(), empty);
        // ... so deleting (here: commenting out) every value line changes nothing.
        let commented: String = shipped
            .lines()
            .map(|line| {
                let code = line.split('#').next().unwrap_or("");
                if code.contains('=') {
                    format!("# {line}\n")
                } else {
                    format!("{line}\n")
                }
            })
            .collect();
        assert!(
            commented
                .lines()
                .filter(|l| l.contains('='))
                .all(|l| l.starts_with('#'))
        );
        assert_eq!(parse(&commented).unwrap(), empty);
    }

    #[test]
    fn a_fifo_as_config_is_a_clear_error_not_a_hang() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("ehsd.toml");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(made.unwrap().success());
        let e = Config::load(&fifo).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "{}: cannot read: a FIFO, not a regular file",
                fifo.display()
            )
        );
    }

    #[test]
    fn the_path_limits_are_the_limits_soft_band_and_speed() {
        let c = parse("[limits]\nvelocity_max_rad_s = 4.0\nangle_soft_min_deg = -10.0\n").unwrap();
        let limits = c.path_limits();
        assert_eq!(limits.velocity_max_rad_s, 4.0);
        assert_eq!(limits.angle_min_rad, -10f64.to_radians());
        assert_eq!(limits.angle_max_rad, 45f64.to_radians());
        let crate_caps = ehs_trajectory::PathLimits::default();
        assert_eq!(
            limits.acceleration_max_rad_s2,
            crate_caps.acceleration_max_rad_s2
        );
    }

    #[test]
    fn a_path_limit_is_named_by_its_key() {
        let c = parse("[limits]\nangle_soft_min_deg = -10.0\n").unwrap();
        let limits = c.path_limits();
        for (limit, name, value) in [
            (
                PathLimit::AngleMin,
                "[limits] angle_soft_min_deg",
                c.limits.angle_soft_min_deg,
            ),
            (
                PathLimit::AngleMax,
                "[limits] angle_soft_max_deg",
                c.limits.angle_soft_max_deg,
            ),
            (
                PathLimit::Velocity,
                "[limits] velocity_max_rad_s",
                c.limits.velocity_max_rad_s,
            ),
        ] {
            assert_eq!(Config::path_limit_name(limit), name);
            let si = limit.of(&limits);
            let configured = if name.ends_with("_deg") {
                si.to_degrees()
            } else {
                si
            };
            assert!(
                (configured - value).abs() < 1e-12,
                "{name}: {configured} vs {value}"
            );
        }
    }
}
