//! What a reload may change: every key of the configuration is either applied by a
//! reload of the running daemon or needs a restart ([`on_reload`]), and [`changes`] lists
//! the keys whose values differ between two configurations, each with its class. A
//! reload that changes a key of the second kind is refused whole.
//!
//! A joint's keys are `joint.<name>.<section>.<key>` (its resolved sections) and
//! `joint.<name>.<key>` (its own: name, node id, interface, mounting); `joint` alone is
//! the number of joints.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::{Config, JointConfig};

/// What a reload does with a changed key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnReload {
    /// The running daemon applies the new value (at a period boundary, all or nothing).
    Applied,
    /// Only a restart of the daemon applies it: a reload that changes it is refused.
    NeedsRestart,
}

/// The class of the dotted key `key` (`section.key`, `controller.smc.K`):
///
/// - applied: `[reference]` (the trajectory is rebuilt and checked), `[limits]` and
///   `[safety]` (while the joint is not active; but `black_box_dir`, checked and capped
///   at start-up), `[controller]` gains `smc.*`, `pid.*` and the predictor filter
///   `predictor.*` (checked in closed loop first), `[telemetry] log_interval_s`;
/// - a restart: everything else: `[plant]`, `[bus]`, `[realtime]`, `[sim]`, `[daemon]`
///   (the socket, its groups and limits), `[telemetry]` (the sinks), and the control law,
///   period, pressure use, estimator and adaptation of `[controller]`.
///
/// A joint's section key (`joint.right.limits.current_max_a`) has the class of the
/// section's key (`limits.current_max_a`); the joints' number and a joint's own keys
/// (`name`, `node_id`, `interface`, `angle_sign`, `angle_offset_rad`) need a restart.
pub fn on_reload(key: &str) -> OnReload {
    if let Some(rest) = key.strip_prefix("joint.") {
        let section_key = rest.split_once('.').map_or("", |(_, k)| k);
        return if section_key.contains('.') {
            on_reload(section_key)
        } else {
            OnReload::NeedsRestart
        };
    }
    let (section, rest) = key.split_once('.').unwrap_or((key, ""));
    let first = rest.split('.').next().unwrap_or("");
    let applied = match section {
        "reference" | "limits" => true,
        "safety" => first != "black_box_dir",
        "controller" => {
            matches!(first, "smc" | "pid")
                || (first == "predictor" && rest != "predictor.model_substeps")
        }
        "telemetry" => first == "log_interval_s",
        _ => false,
    };
    if applied {
        OnReload::Applied
    } else {
        OnReload::NeedsRestart
    }
}

/// One key whose value differs between two configurations.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Change {
    /// The dotted key, e.g. `daemon.operator_group`.
    pub key: String,
    /// Whether a reload applies it.
    pub on_reload: OnReload,
}

impl Change {
    /// The key as the file writes it: `[daemon] operator_group`, `[controller.smc] K`,
    /// `[joint "right"] [limits] current_max_a`, `[joint "right"] node_id`, `[[joint]]`.
    pub fn display_key(&self) -> String {
        if self.key == "joint" {
            return "[[joint]]".into();
        }
        if let Some((name, rest)) = self
            .key
            .strip_prefix("joint.")
            .and_then(|r| r.split_once('.'))
        {
            return match rest.rsplit_once('.') {
                Some((table, key)) => format!("[joint \"{name}\"] [{table}] {key}"),
                None => format!("[joint \"{name}\"] {rest}"),
            };
        }
        match self.key.rsplit_once('.') {
            Some((table, key)) => format!("[{table}] {key}"),
            None => self.key.clone(),
        }
    }
}

/// The keys whose values differ from `old` to `new`, in key order (a key set in one
/// and defaulted in the other counts only if the values differ). The simulated joint's
/// plant read from `[sim] plant_file` counts as that key. Then the joints' changes
/// ([`joint_changes`]).
pub fn changes(old: &Config, new: &Config) -> Vec<Change> {
    let (a, b) = (flatten(old), flatten(new));
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let mut changed: Vec<Change> = keys
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| Change {
            key: k.clone(),
            on_reload: on_reload(k),
        })
        .collect();
    if old.sim.plant != new.sim.plant && !changed.iter().any(|c| c.key == "sim.plant_file") {
        changed.push(Change {
            key: "sim.plant_file".into(),
            on_reload: on_reload("sim.plant_file"),
        });
    }
    let joints = joint_changes(old.joints(), new.joints(), &changed);
    changed.extend(joints);
    changed
}

/// The joints' changes: their number (`joint`), a joint's own keys, and the keys of its
/// resolved sections that differ where the top-level key (in `top`) did not change, so
/// that a top-level change is listed once (the joints' sections follow its class).
fn joint_changes(old: &[JointConfig], new: &[JointConfig], top: &[Change]) -> Vec<Change> {
    let change = |key: String| Change {
        on_reload: on_reload(&key),
        key,
    };
    if old.len() != new.len() {
        return vec![change("joint".into())];
    }
    let mut out = Vec::new();
    for (o, n) in old.iter().zip(new) {
        let own = [
            ("name", o.name != n.name),
            ("node_id", o.node_id != n.node_id),
            ("interface", o.interface != n.interface),
            ("angle_sign", o.mounting.angle_sign != n.mounting.angle_sign),
            (
                "angle_offset_rad",
                o.mounting.angle_offset_rad != n.mounting.angle_offset_rad,
            ),
        ];
        let name = &o.name;
        out.extend(
            own.iter()
                .filter(|(_, differ)| *differ)
                .map(|(key, _)| change(format!("joint.{name}.{key}"))),
        );
        let (a, b) = (joint_sections(o), joint_sections(n));
        let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
        keys.sort();
        keys.dedup();
        for key in keys.into_iter().filter(|k| a.get(*k) != b.get(*k)) {
            if !top.iter().any(|c| &c.key == key) {
                out.push(change(format!("joint.{name}.{key}")));
            }
        }
        let plant_file = "sim.plant_file";
        let listed =
            |c: &Change| c.key == plant_file || c.key == format!("joint.{name}.{plant_file}");
        if o.sim.plant != n.sim.plant && !top.iter().chain(&out).any(listed) {
            out.push(change(format!("joint.{name}.{plant_file}")));
        }
    }
    out
}

/// Every leaf value of a joint's sections by its dotted key (`limits.current_max_a`).
fn joint_sections(joint: &JointConfig) -> BTreeMap<String, toml::Value> {
    let mut out = BTreeMap::new();
    walk_value("plant", &joint.plant, &mut out);
    walk_value("limits", &joint.limits, &mut out);
    walk_value("controller", &joint.controller, &mut out);
    walk_value("reference", &joint.reference, &mut out);
    walk_value("sim", &joint.sim, &mut out);
    out
}

/// The leaves of `section` (a serialisable section) under `prefix`.
fn walk_value<T: Serialize>(prefix: &str, section: &T, out: &mut BTreeMap<String, toml::Value>) {
    if let Ok(toml::Value::Table(table)) = toml::Value::try_from(section) {
        walk(prefix, &table, out);
    }
}

/// Every leaf value of `config` by its dotted key (arrays are one value).
fn flatten(config: &Config) -> BTreeMap<String, toml::Value> {
    let mut out = BTreeMap::new();
    // A `Config` always serialises: its fields are numbers, strings, booleans, arrays
    // and tables (an error would leave the map empty and every key "changed").
    if let Ok(toml::Value::Table(mut table)) = toml::Value::try_from(config) {
        // The joints are compared resolved ([`joint_changes`]), not as written.
        table.remove("joint");
        walk("", &table, &mut out);
    }
    out
}

fn walk(prefix: &str, table: &toml::Table, out: &mut BTreeMap<String, toml::Value>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => walk(&key, t, out),
            v => {
                out.insert(key, v.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn parse(text: &str) -> Config {
        Config::parse(text, Path::new("<test>")).unwrap()
    }

    #[test]
    fn the_same_values_spelled_out_or_defaulted_are_no_change() {
        let defaulted = parse("");
        let spelled = parse(
            "[limits]\nangle_soft_min_deg = -20.0\n[daemon]\nsocket_path = \"/run/ehsd/ehsd.sock\"\n",
        );
        assert!(changes(&defaulted, &spelled).is_empty());
    }

    #[test]
    fn socket_roles_the_socket_and_sinks_need_a_restart_limits_and_gains_do_not() {
        let old = parse("");
        let new = parse(
            "[daemon]\noperator_group = \"wheel\"\nsocket_path = \"/tmp/x.sock\"\n\
             [telemetry]\ncsv_path = \"x.csv\"\nlog_interval_s = 2.0\n\
             [limits]\nvelocity_max_rad_s = 1.0\n[controller.smc]\nK = 1.0\n",
        );
        let got: Vec<(String, OnReload)> = changes(&old, &new)
            .into_iter()
            .map(|c| (c.display_key(), c.on_reload))
            .collect();
        use OnReload::{Applied, NeedsRestart};
        assert_eq!(
            got,
            [
                ("[controller.smc] K".to_owned(), Applied),
                ("[daemon] operator_group".to_owned(), NeedsRestart),
                ("[daemon] socket_path".to_owned(), NeedsRestart),
                ("[limits] velocity_max_rad_s".to_owned(), Applied),
                ("[telemetry] csv_path".to_owned(), NeedsRestart),
                ("[telemetry] log_interval_s".to_owned(), Applied),
            ]
        );
    }

    #[test]
    fn every_key_of_the_configuration_has_a_class_and_the_restart_sections_are_whole() {
        let all = flatten(&Config::default());
        assert!(all.len() > 80, "{} keys", all.len());
        for key in all.keys() {
            let section = key.split('.').next().unwrap();
            if matches!(section, "plant" | "bus" | "realtime" | "sim" | "daemon") {
                assert_eq!(on_reload(key), OnReload::NeedsRestart, "{key}");
            }
        }
        for key in [
            "controller.kind",
            "controller.period_s",
            "controller.use_pressure",
            "controller.predictor.model_substeps",
            "controller.estimator.jerk_psd",
            "controller.adaptation.enabled",
            "safety.black_box_dir",
            "telemetry.disk_cap_mb",
        ] {
            assert!(all.contains_key(key), "{key} is not a key");
            assert_eq!(on_reload(key), OnReload::NeedsRestart, "{key}");
        }
        for key in [
            "controller.smc.K",
            "controller.pid.kp_a_per_rad",
            "controller.predictor.correction_hz",
            "controller.predictor.anchor_hz",
            "reference.trajectory",
            "reference.blend_s",
            "limits.current_max_a",
            "safety.ramp_s",
            "telemetry.log_interval_s",
        ] {
            assert!(all.contains_key(key), "{key} is not a key");
            assert_eq!(on_reload(key), OnReload::Applied, "{key}");
        }
    }
    /// Two joints on the sim backend, `right` (node 2) with `extra` in its table.
    fn two(top: &str, extra: &str) -> Config {
        parse(&format!(
            "[bus]\nbackend = \"sim\"\n{top}\n[[joint]]\nname = \"left\"\nnode_id = 1\n\
             [[joint]]\nname = \"right\"\nnode_id = 2\n{extra}\n"
        ))
    }

    fn classes(old: &Config, new: &Config) -> Vec<(String, OnReload)> {
        changes(old, new)
            .into_iter()
            .map(|c| (c.display_key(), c.on_reload))
            .collect()
    }

    #[test]
    fn a_joints_overrides_follow_the_class_of_their_section() {
        use OnReload::{Applied, NeedsRestart};
        let old = two("", "");
        let new = two(
            "",
            "[joint.limits]\ncurrent_max_a = 0.008\n[joint.controller.smc]\nK = 2.0\n\
             [joint.controller.estimator]\njerk_psd = 2.0\n[joint.plant]\nJ = 1.1\n\
             [joint.reference]\nphase_offset = 0.5\n[joint.sim]\nstuck_valve_after_s = 2.0",
        );
        assert_eq!(
            classes(&old, &new),
            [
                (
                    "[joint \"right\"] [controller.estimator] jerk_psd".to_owned(),
                    NeedsRestart
                ),
                ("[joint \"right\"] [controller.smc] K".to_owned(), Applied),
                (
                    "[joint \"right\"] [limits] current_max_a".to_owned(),
                    Applied
                ),
                ("[joint \"right\"] [plant] J".to_owned(), NeedsRestart),
                (
                    "[joint \"right\"] [reference] phase_offset".to_owned(),
                    Applied
                ),
                (
                    "[joint \"right\"] [sim] stuck_valve_after_s".to_owned(),
                    NeedsRestart
                ),
            ]
        );
        // A top-level change is listed once, not again for every joint it reaches.
        let top = two("[limits]\nvelocity_max_rad_s = 4.0", "");
        assert_eq!(
            classes(&old, &top),
            [("[limits] velocity_max_rad_s".to_owned(), Applied)]
        );
        // An override equal to the value it overrides changes nothing.
        let same = two("", "[joint.limits]\nangle_soft_min_deg = -20.0");
        assert!(changes(&old, &same).is_empty());
    }

    #[test]
    fn a_joints_identity_mounting_and_the_number_of_joints_need_a_restart() {
        use OnReload::NeedsRestart;
        let old = two("", "");
        for (extra, key) in [
            ("interface = \"can1\"", "[joint \"right\"] interface"),
            ("angle_sign = -1", "[joint \"right\"] angle_sign"),
            (
                "angle_offset_rad = 0.1",
                "[joint \"right\"] angle_offset_rad",
            ),
        ] {
            assert_eq!(
                classes(&old, &two("", extra)),
                [(key.to_owned(), NeedsRestart)]
            );
        }
        let moved = parse(
            "[bus]\nbackend = \"sim\"\n[[joint]]\nname = \"left\"\nnode_id = 1\n\
             [[joint]]\nname = \"right\"\nnode_id = 3\n",
        );
        assert_eq!(
            classes(&old, &moved),
            [("[joint \"right\"] node_id".to_owned(), NeedsRestart)]
        );
        let renamed = parse(
            "[bus]\nbackend = \"sim\"\n[[joint]]\nname = \"left\"\nnode_id = 1\n\
             [[joint]]\nname = \"r\"\nnode_id = 2\n",
        );
        assert_eq!(
            classes(&old, &renamed),
            [("[joint \"right\"] name".to_owned(), NeedsRestart)]
        );
        let one = parse("[bus]\nbackend = \"sim\"\n");
        assert_eq!(
            classes(&old, &one),
            [("[[joint]]".to_owned(), NeedsRestart)]
        );
        assert_eq!(on_reload("joint.right.node_id"), NeedsRestart);
        assert_eq!(
            on_reload("joint.right.limits.current_max_a"),
            OnReload::Applied
        );
        assert_eq!(on_reload("joint"), NeedsRestart);
    }
}
