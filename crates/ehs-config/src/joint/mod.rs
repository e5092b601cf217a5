//! `[[joint]]`: the joints one daemon drives (1 to 4, in file order), each with its node
//! id, interface, mounting and overrides of the per-joint sections, resolved at load into
//! [`JointConfig`]s. A file without `[[joint]]` is one joint `hip` on node 1.
//!
//! An override table (`[joint.plant]`, `[joint.limits]`, `[joint.controller]`,
//! `[joint.reference]`, `[joint.sim]`) is merged key by key into the top-level section's
//! TOML value before it is deserialised, so the merged section meets the same strict
//! parsing and validation as the top-level one. What cannot differ per joint is refused:
//! the common sections (`[bus]`, `[realtime]`, `[safety]`, `[telemetry]`, `[daemon]`),
//! `[controller] period_s` and `kind`, `[plant] rated_current`.

use std::fmt;

use ehs_control::ControllerParams;
use ehs_model::{Mounting, PlantParams};
use ehs_safety::LimitsParams;
use ehs_trajectory::ReferenceParams;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use std::path::Path;

use crate::locate::{locate, locate_joint};
use crate::sections::check_interface;
use crate::{Backend, Config, ConfigError, SectionInvalid, SimParams};

#[cfg(test)]
mod tests;

/// Most joints one daemon drives (the protocol's node ids 1..=4).
pub const MAX_JOINTS: usize = 4;
/// Longest joint name, characters.
pub const MAX_NAME_LEN: usize = 32;
/// The joint of a configuration without `[[joint]]`.
pub const IMPLICIT_JOINT: &str = "hip";

/// One joint as the daemon drives it: its `[[joint]]` table resolved against the
/// top-level sections (or those sections themselves, for the one joint of a file without
/// `[[joint]]`).
#[derive(Clone, Debug, PartialEq)]
pub struct JointConfig {
    /// Unique name, `[a-z0-9_]+`, 1 to 32 characters.
    pub name: String,
    /// The joint node's id on its bus (1..=4, unique): sets its CAN IDs and data IDs.
    pub node_id: u8,
    /// The SocketCAN interface of the joint's node.
    pub interface: String,
    /// Raw sensor coordinates to joint coordinates.
    pub mounting: Mounting,
    /// The controller's model of this joint.
    pub plant: PlantParams,
    /// This joint's trip limits, soft band and current limiter.
    pub limits: LimitsParams,
    /// This joint's gains, predictor, estimator and adaptation.
    pub controller: ControllerParams,
    /// This joint's reference trajectory.
    pub reference: ReferenceParams,
    /// This joint's simulated plant and valve faults (sim backend).
    pub sim: SimParams,
}

/// A `[[joint]]` table as written.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct JointTable {
    name: String,
    node_id: u8,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    interface: Option<String>,
    #[serde(default = "plus_one")]
    angle_sign: f64,
    #[serde(default)]
    angle_offset_rad: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    plant: Option<toml::Table>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    limits: Option<toml::Table>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    controller: Option<toml::Table>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    reference: Option<toml::Table>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sim: Option<toml::Table>,
    /// The common sections, accepted by the parser only to be refused by name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bus: Option<toml::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    realtime: Option<toml::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    safety: Option<toml::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    telemetry: Option<toml::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    daemon: Option<toml::Value>,
}

fn plus_one() -> f64 {
    1.0
}

/// What in a `[[joint]]` table is wrong: displayed as `[joint "right"] [limits]
/// angle_soft_min_deg: reason` (no section for the table's own keys, no key for a whole
/// section).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) struct JointInvalid {
    /// The joint's 0-based index in file order.
    pub index: usize,
    /// The joint's name as written.
    pub joint: String,
    /// The section the key is in (`limits`), or `None` for the table's own keys.
    pub section: Option<&'static str>,
    /// The key, dotted within its section (`smc.K`), or empty for a whole section.
    pub key: String,
    /// Why.
    pub reason: String,
}

impl fmt::Display for JointInvalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[joint \"{}\"]", self.joint)?;
        if let Some(section) = self.section {
            write!(f, " [{section}]")?;
        }
        if !self.key.is_empty() {
            write!(f, " {}", self.key)?;
        }
        write!(f, ": {}", self.reason)
    }
}

/// The keys of the per-joint sections that are common to every joint, and why.
const COMMON_KEYS: [(&str, &str, &str); 3] = [
    ("controller", "period_s", "one loop, one period"),
    ("controller", "kind", "one control law for every joint"),
    (
        "plant",
        "rated_current",
        "the CAN protocol scales every valve current by it, [bus.protocol] rated_current_a",
    ),
];

impl JointTable {
    /// The common sections written in this table, each with why it is common.
    fn common_sections(&self) -> impl Iterator<Item = (&'static str, &'static str)> + '_ {
        [
            (
                "bus",
                &self.bus,
                "one bus setup; a joint's own interface is its interface key",
            ),
            ("realtime", &self.realtime, "one control thread"),
            (
                "safety",
                &self.safety,
                "one arming rule and one stop for every joint, one black box",
            ),
            ("telemetry", &self.telemetry, "one telemetry of every joint"),
            ("daemon", &self.daemon, "one daemon"),
        ]
        .into_iter()
        .filter(|(_, v, _)| v.is_some())
        .map(|(s, _, why)| (s, why))
    }

    /// The override table of `section`, if written.
    fn overrides(&self, section: &str) -> Option<&toml::Table> {
        match section {
            "plant" => self.plant.as_ref(),
            "limits" => self.limits.as_ref(),
            "controller" => self.controller.as_ref(),
            "reference" => self.reference.as_ref(),
            "sim" => self.sim.as_ref(),
            _ => None,
        }
    }
}

impl Config {
    /// Resolves [`Config::joints`] anew from the sections and the `[[joint]]` tables as
    /// they are now (after a section was changed in code, e.g. by a test), reading the
    /// plant files named, and checks them as loading does (errors without a location).
    pub fn resolve(&mut self) -> Result<(), ConfigError> {
        let origin = Path::new("<config>");
        self.validate().map_err(|e| ConfigError {
            path: origin.to_owned(),
            location: None,
            reason: e.to_string(),
        })?;
        self.resolve_in("", origin)
    }

    /// [`Config::resolve`], with the errors located in `text`.
    pub(crate) fn resolve_in(&mut self, text: &str, origin: &Path) -> Result<(), ConfigError> {
        let error = |location, reason| ConfigError {
            path: origin.to_owned(),
            location,
            reason,
        };
        let daemon_plant = self.plant.clone();
        self.sim.load_plant(&daemon_plant).map_err(|reason| {
            let at = locate(text, "sim", "plant_file");
            error(at, format!("[sim] plant_file: {reason}"))
        })?;
        let mut joints = self.resolve_tables().map_err(|e| {
            let at = locate_joint(text, e.index, e.section.unwrap_or("joint"), &e.key);
            error(at, e.to_string())
        })?;
        for (index, joint) in joints.iter_mut().enumerate() {
            if joint.sim.plant_file == self.sim.plant_file {
                joint.sim.plant.clone_from(&self.sim.plant);
                continue;
            }
            joint.sim.load_plant(&joint.plant).map_err(|reason| {
                let at = locate_joint(text, index, "sim", "plant_file");
                error(
                    at,
                    format!("[joint \"{}\"] [sim] plant_file: {reason}", joint.name),
                )
            })?;
        }
        self.joints = joints;
        self.check_buses(text)
            .map_err(|(location, reason)| error(location, reason))
    }

    /// The one joint of a configuration without `[[joint]]`: `hip` on node 1 and
    /// `[bus] interface`, mounted as the identity, with the top-level sections.
    pub(crate) fn implicit_joint(&self) -> JointConfig {
        JointConfig {
            name: IMPLICIT_JOINT.into(),
            node_id: 1,
            interface: self.bus.interface.clone(),
            mounting: Mounting::IDENTITY,
            plant: self.plant.clone(),
            limits: self.limits,
            controller: self.controller.clone(),
            reference: self.reference.clone(),
            sim: self.sim.clone(),
        }
    }

    /// The joints of the `[[joint]]` tables (the top-level `[sim]` plant file already
    /// read), checked one by one and together; plant files named only in a joint's
    /// `[joint.sim]` are not read yet (their `sim.plant` is `None`).
    pub(crate) fn resolve_tables(&self) -> Result<Vec<JointConfig>, JointInvalid> {
        if self.joint.is_empty() {
            return Ok(vec![self.implicit_joint()]);
        }
        if self.joint.len() > MAX_JOINTS {
            let last = self.joint.len() - 1;
            return Err(JointInvalid {
                index: last,
                joint: self.joint[last].name.clone(),
                section: None,
                key: String::new(),
                reason: format!(
                    "at most {MAX_JOINTS} [[joint]] tables (node ids 1..=4), got {}",
                    self.joint.len()
                ),
            });
        }
        let mut joints: Vec<JointConfig> = Vec::with_capacity(self.joint.len());
        for (index, table) in self.joint.iter().enumerate() {
            let fail = |section: Option<&'static str>, key: &str, reason: String| JointInvalid {
                index,
                joint: table.name.clone(),
                section,
                key: key.to_owned(),
                reason,
            };
            let joint = self
                .resolve_table(table)
                .map_err(|(s, k, r)| fail(s, &k, r))?;
            if let Some(other) = joints.iter().find(|j| j.name == joint.name) {
                return Err(fail(
                    None,
                    "name",
                    format!("'{}' names two joints", other.name),
                ));
            }
            if let Some(other) = joints.iter().find(|j| j.node_id == joint.node_id) {
                return Err(fail(
                    None,
                    "node_id",
                    format!(
                        "{} is joint \"{}\"'s already (every joint needs its own)",
                        joint.node_id, other.name
                    ),
                ));
            }
            joints.push(joint);
        }
        Ok(joints)
    }

    /// One table resolved and checked; on failure the section, key and reason.
    fn resolve_table(
        &self,
        table: &JointTable,
    ) -> Result<JointConfig, (Option<&'static str>, String, String)> {
        let own = |key: &str, reason: String| (None, key.to_owned(), reason);
        check_name(&table.name).map_err(|r| own("name", r))?;
        if !ehs_protocol::NODE_IDS.contains(&table.node_id) {
            return Err(own(
                "node_id",
                format!(
                    "must be 1 to 4 (the joint node's id), got {}",
                    table.node_id
                ),
            ));
        }
        let interface = table.interface.as_ref().unwrap_or(&self.bus.interface);
        if self.bus.backend == Backend::Socketcan || table.interface.is_some() {
            check_interface(interface).map_err(|e| own(e.key, e.reason))?;
        }
        let mounting = Mounting {
            angle_sign: table.angle_sign,
            angle_offset_rad: table.angle_offset_rad,
        };
        mounting.validate().map_err(|e| own(e.key, e.reason))?;
        if let Some((section, why)) = table.common_sections().next() {
            let reason = format!("cannot differ per joint ({why})");
            return Err((Some(section), String::new(), reason));
        }
        for (section, key, why) in COMMON_KEYS {
            if table
                .overrides(section)
                .is_some_and(|t| t.contains_key(key))
            {
                let s = section_name(section);
                return Err((
                    Some(s),
                    key.into(),
                    format!("cannot differ per joint ({why})"),
                ));
            }
        }
        let joint = JointConfig {
            name: table.name.clone(),
            node_id: table.node_id,
            interface: interface.clone(),
            mounting,
            plant: merged(&self.plant, table, "plant")?,
            limits: merged(&self.limits, table, "limits")?,
            controller: merged(&self.controller, table, "controller")?,
            reference: merged(&self.reference, table, "reference")?,
            sim: merged(&self.sim, table, "sim")?,
        };
        self.check_joint(&joint)
            .map_err(|e| (Some(e.section), e.invalid.key.to_owned(), e.invalid.reason))?;
        Ok(joint)
    }

    /// The checks of the per-joint sections (each section's own and the ones across
    /// them), on one joint's.
    pub(crate) fn check_joint(&self, joint: &JointConfig) -> Result<(), SectionInvalid> {
        use crate::in_section;
        joint.plant.validate().map_err(in_section("plant"))?;
        joint
            .controller
            .validate()
            .map_err(in_section("controller"))?;
        joint
            .reference
            .validate()
            .map_err(in_section("reference"))?;
        joint.limits.validate().map_err(in_section("limits"))?;
        crate::check_current_max(&joint.limits, &joint.plant)?;
        joint
            .sim
            .validate(self.bus.backend)
            .map_err(in_section("sim"))?;
        crate::check_dead_time_band(&joint.controller, &self.safety)
    }
}

/// The `&'static` name of a per-joint section.
fn section_name(section: &str) -> &'static str {
    match section {
        "plant" => "plant",
        "limits" => "limits",
        "controller" => "controller",
        "reference" => "reference",
        _ => "sim",
    }
}

/// `[a-z0-9_]+`, 1 to 32 characters.
fn check_name(name: &str) -> Result<(), String> {
    let chars_ok = name
        .chars()
        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
    if name.is_empty() || name.len() > MAX_NAME_LEN || !chars_ok {
        return Err(format!(
            "'{name}' is not a joint name (1 to {MAX_NAME_LEN} of a-z, 0-9 and _)"
        ));
    }
    Ok(())
}

/// `base` with the keys of the joint's `section` override table, merged as TOML values
/// (tables key by key, anything else replaced) and deserialised strictly.
fn merged<T: Serialize + DeserializeOwned + Clone>(
    base: &T,
    table: &JointTable,
    section: &str,
) -> Result<T, (Option<&'static str>, String, String)> {
    let Some(over) = table.overrides(section) else {
        return Ok(base.clone());
    };
    let s = section_name(section);
    let serialised = toml::Value::try_from(base);
    let Ok(toml::Value::Table(value)) = serialised else {
        let why = "the top-level section does not serialise as a table";
        return Err((Some(s), String::new(), why.into()));
    };
    let mut all = value.clone();
    merge(&mut all, over);
    toml::Value::Table(all).try_into::<T>().map_err(|e| {
        let message = e.message().trim().to_owned();
        let key = unknown_field(&message).or_else(|| {
            // Which key: the first whose value alone does not deserialise.
            leaves("", over).into_iter().find_map(|(key, single)| {
                let mut one = value.clone();
                merge(&mut one, &single);
                toml::Value::Table(one)
                    .try_into::<T>()
                    .is_err()
                    .then_some(key)
            })
        });
        (Some(s), key.unwrap_or_default(), message)
    })
}

/// Every leaf of `table` as its dotted key (under `prefix`) and a table holding it alone.
fn leaves(prefix: &str, table: &toml::Table) -> Vec<(String, toml::Table)> {
    let mut out = Vec::new();
    for (key, value) in table {
        let dotted = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        let alone = |inner: toml::Value| toml::Table::from_iter([(key.clone(), inner)]);
        match value {
            toml::Value::Table(sub) => out.extend(
                leaves(&dotted, sub)
                    .into_iter()
                    .map(|(k, t)| (k, alone(t.into()))),
            ),
            leaf => out.push((dotted, alone(leaf.clone()))),
        }
    }
    out
}

/// `over` merged into `base`: tables key by key, any other value replaced.
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

/// The field an "unknown field `x`, expected ..." message names.
fn unknown_field(message: &str) -> Option<String> {
    let rest = message.strip_prefix("unknown field `")?;
    rest.split_once('`').map(|(field, _)| field.to_owned())
}
