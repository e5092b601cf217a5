//! `[sim]`: the sim backend's joint when it is not the controller's model: its `[plant]`
//! from another file, and valve faults injected for tests and demonstrations.

use std::path::Path;

use ehs_invalid::Invalid;
use ehs_model::PlantParams;
use serde::{Deserialize, Serialize};

use crate::{Backend, Config, read_config_file};

/// Latest injection time accepted, s (about 11.6 days).
const MAX_INJECTION_S: f64 = 1.0e6;

/// `[sim]`: only with `[bus] backend = "sim"`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// A configuration file whose `[plant]` the simulated joint takes (its dead time
    /// included), relative to the working directory; empty: the joint is `[plant]`.
    /// Only its `[plant]` is used; its `rated_current` must equal `[plant]`'s.
    pub plant_file: String,
    /// The valve reverses (flow opposite to the command) this long after the daemon
    /// started, simulated time, s.
    pub reversed_valve_after_s: Option<f64>,
    /// The spool sticks at its opening this long after the daemon started, simulated
    /// time, s.
    pub stuck_valve_after_s: Option<f64>,
    /// The plant read from `plant_file` when the configuration was loaded (not a key).
    #[serde(skip)]
    pub plant: Option<PlantParams>,
}

impl SimParams {
    /// Whether anything is set: only the sim backend may have it.
    fn is_set(&self) -> bool {
        !self.plant_file.is_empty()
            || self.reversed_valve_after_s.is_some()
            || self.stuck_valve_after_s.is_some()
    }

    /// Checks the keys (not the file: [`SimParams::load_plant`]).
    pub fn validate(&self, backend: Backend) -> Result<(), Invalid> {
        if backend != Backend::Sim && self.is_set() {
            let key = if self.plant_file.is_empty() {
                if self.reversed_valve_after_s.is_some() {
                    "reversed_valve_after_s"
                } else {
                    "stuck_valve_after_s"
                }
            } else {
                "plant_file"
            };
            return Err(Invalid::new(
                key,
                "only for [bus] backend = \"sim\" (it sets up the simulated joint; a real \
                 joint is what it is)",
            ));
        }
        if self.plant_file.trim() != self.plant_file {
            return Err(Invalid::new(
                "plant_file",
                format!("'{}' has leading or trailing spaces", self.plant_file),
            ));
        }
        for (key, value) in [
            ("reversed_valve_after_s", self.reversed_valve_after_s),
            ("stuck_valve_after_s", self.stuck_valve_after_s),
        ] {
            if let Some(v) = value
                && !(v.is_finite() && (0.0..=MAX_INJECTION_S).contains(&v))
            {
                return Err(Invalid::new(
                    key,
                    format!("must be in [0, {MAX_INJECTION_S:e}] s, got {v}"),
                ));
            }
        }
        Ok(())
    }

    /// Reads `plant_file` (if set) into `plant`: the file must be a valid configuration
    /// and its `[plant] rated_current` must equal `daemon`'s (the CAN protocol scales
    /// the valve current by it). The error names the file and the reason, on one line.
    pub fn load_plant(&mut self, daemon: &PlantParams) -> Result<(), String> {
        if self.plant_file.is_empty() {
            self.plant = None;
            return Ok(());
        }
        let path = Path::new(&self.plant_file);
        let text = read_config_file(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let file = Config::parse_unresolved(&text, path).map_err(|e| e.to_string())?;
        let rated = file.plant.rated_current;
        if (rated - daemon.rated_current).abs() > 1e-12 {
            return Err(format!(
                "{}: [plant] rated_current must equal this file's ({} A: the CAN protocol \
                 scales the valve current by it), got {rated} A",
                path.display(),
                daemon.rated_current
            ));
        }
        self.plant = Some(file.plant);
        Ok(())
    }

    /// The simulated joint's plant: the plant file's, or `daemon`'s.
    pub fn joint_plant<'a>(&'a self, daemon: &'a PlantParams) -> &'a PlantParams {
        self.plant.as_ref().unwrap_or(daemon)
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::ConfigError;

    /// A sim config naming `plant_file`, parsed.
    fn with_plant_file(plant_file: &Path, extra: &str) -> Result<Config, ConfigError> {
        let text = format!(
            "[bus]\nbackend = \"sim\"\n\n[sim]\nplant_file = \"{}\"\n{extra}",
            plant_file.display()
        );
        Config::parse(&text, Path::new("daemon.toml"))
    }

    fn plant_file(dir: &tempfile::TempDir, text: &str) -> PathBuf {
        let path = dir.path().join("plant.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn the_joint_takes_the_files_plant_and_the_controller_keeps_its_own() {
        let dir = tempfile::tempdir().unwrap();
        let path = plant_file(&dir, "[plant]\nJ = 1.2\ndead_time_s = 0.1075\n");
        let c = with_plant_file(&path, "").unwrap();
        let joint = c.sim.joint_plant(&c.plant);
        assert_eq!((joint.J, joint.dead_time_s), (1.2, 0.1075));
        assert_eq!(c.plant, PlantParams::default());
        // Without a file the joint is [plant].
        let c = Config::parse("[bus]\nbackend = \"sim\"\n", Path::new("d.toml")).unwrap();
        assert_eq!(c.sim.joint_plant(&c.plant), &c.plant);
    }

    #[test]
    fn a_missing_file_is_one_line_naming_both_files_and_the_reason() {
        let e = with_plant_file(Path::new("/nonexistent/plant.toml"), "").unwrap_err();
        let line = e.to_string();
        assert!(
            line.starts_with(
                "daemon.toml:5:14: [sim] plant_file: /nonexistent/plant.toml: cannot read:"
            ),
            "{line}"
        );
        assert_eq!(line.lines().count(), 1);
    }

    #[test]
    fn an_invalid_plant_file_names_its_line_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = plant_file(&dir, "[plant]\nJ = 1.2\nKv = -1.0\n");
        let line = with_plant_file(&path, "").unwrap_err().to_string();
        let inner = format!("{}:3:6: [plant] Kv", path.display());
        assert!(line.contains(&inner), "{line}");
        assert!(
            line.starts_with("daemon.toml:5:14: [sim] plant_file: "),
            "{line}"
        );
        let path = plant_file(&dir, "[plant]\nJ = = 1\n");
        let line = with_plant_file(&path, "").unwrap_err().to_string();
        assert!(line.contains(&format!("{}:2:", path.display())), "{line}");
    }

    #[test]
    fn the_plant_files_rated_current_must_be_the_daemons() {
        let dir = tempfile::tempdir().unwrap();
        let path = plant_file(
            &dir,
            "[plant]\nrated_current = 0.02\ncurrent_limit = 0.02\n",
        );
        let line = with_plant_file(&path, "").unwrap_err().to_string();
        assert!(
            line.contains("rated_current must equal this file's (0.01 A"),
            "{line}"
        );
        assert!(line.contains("got 0.02 A"), "{line}");
    }

    #[test]
    fn a_plant_files_own_plant_file_is_not_followed() {
        let dir = tempfile::tempdir().unwrap();
        let inner = dir.path().join("inner.toml");
        std::fs::write(&inner, "[plant]\nJ = 2.0\n").unwrap();
        let text = format!(
            "[bus]\nbackend = \"sim\"\n[plant]\nJ = 1.5\n[sim]\nplant_file = \"{}\"\n",
            inner.display()
        );
        let path = plant_file(&dir, &text);
        let c = with_plant_file(&path, "").unwrap();
        assert_eq!(c.sim.joint_plant(&c.plant).J, 1.5);
    }

    #[test]
    fn sim_keys_need_the_sim_backend() {
        for key in [
            "plant_file = \"p.toml\"",
            "reversed_valve_after_s = 1.0",
            "stuck_valve_after_s = 2.0",
        ] {
            let text = format!("[bus]\nbackend = \"socketcan\"\n\n[sim]\n{key}\n");
            let e = Config::parse(&text, Path::new("d.toml")).unwrap_err();
            let name = key.split(' ').next().unwrap();
            assert!(
                e.reason
                    .starts_with(&format!("[sim] {name}: only for [bus] backend = \"sim\"")),
                "{e}"
            );
            assert_eq!(e.location.map(|l| l.0), Some(5), "{e}");
        }
        // An empty plant file is none: fine on a real bus (as config/ehsd.toml has it).
        let text = "[bus]\nbackend = \"socketcan\"\n[sim]\nplant_file = \"\"\n";
        assert!(Config::parse(text, Path::new("d.toml")).is_ok());
    }

    #[test]
    fn injection_times_are_checked() {
        for v in ["-1.0", "nan", "inf", "2e6"] {
            let text = format!("[bus]\nbackend = \"sim\"\n[sim]\nstuck_valve_after_s = {v}\n");
            let e = Config::parse(&text, Path::new("d.toml")).unwrap_err();
            assert!(
                e.reason
                    .starts_with("[sim] stuck_valve_after_s: must be in"),
                "{e}"
            );
        }
        let text = "[bus]\nbackend = \"sim\"\n[sim]\nreversed_valve_after_s = 0.5\n";
        let c = Config::parse(text, Path::new("d.toml"));
        assert_eq!(c.unwrap().sim.reversed_valve_after_s, Some(0.5));
    }

    #[test]
    fn the_dead_time_band_must_be_inside_the_search_span() {
        let e = Config::parse("[safety]\ndead_time_band_s = 0.012\n", Path::new("d.toml"));
        let e = e.unwrap_err();
        assert!(
            e.reason
                .contains("must be below [controller.adaptation] dead_time_search_s"),
            "{e}"
        );
        assert_eq!(e.location.map(|l| l.0), Some(2));
        let without =
            "[safety]\ndead_time_band_s = 0.05\n[controller.adaptation]\nenabled = false\n";
        assert!(Config::parse(without, Path::new("d.toml")).is_ok());
    }

    #[test]
    fn the_simulated_rig_is_valid_from_the_repositorys_root() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let text = std::fs::read_to_string(root.join("config/sim-rig.toml")).unwrap();
        let relative = "config/sim-mismatched-plant.toml";
        assert!(text.contains(&format!("plant_file = \"{relative}\"")));
        // As ehsd run from the root reads it.
        let absolute = root.join(relative).display().to_string();
        let c = Config::parse(
            &text.replace(relative, &absolute),
            Path::new("sim-rig.toml"),
        );
        let c = c.unwrap();
        assert_eq!(c.bus.backend, Backend::Sim);
        assert_eq!(c.reference.trajectory.to_string(), "excitation");
        assert!(!c.telemetry.csv_path.is_empty());
        assert_eq!(c.sim.joint_plant(&c.plant).dead_time_s, 0.107);
        assert_eq!(c.plant.dead_time_s, 0.1);
    }

    #[test]
    fn the_shipped_mismatched_plant_is_what_its_comments_say() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let path = root.join("config/sim-mismatched-plant.toml");
        let mut sim = SimParams {
            plant_file: path.display().to_string(),
            ..SimParams::default()
        };
        let nominal = PlantParams::default();
        sim.load_plant(&nominal).unwrap();
        let p = sim.joint_plant(&nominal);
        let ratio = |a: f64, b: f64| (a / b * 1e6).round() / 1e6;
        assert_eq!(ratio(p.Kv, nominal.Kv), 0.8);
        assert_eq!(ratio(p.Ps, nominal.Ps), 1.1);
        assert_eq!(ratio(p.J, nominal.J), 1.2);
        assert_eq!(ratio(p.B, nominal.B), 0.8);
        assert_eq!(p.dead_time_s, 0.107);
        // The limits it must stay within: chamber pressures up to its supply.
        let limits = Config::load(&root.join("config/ehsd.toml")).unwrap().limits;
        assert!(p.Ps <= limits.pressure_max_pa);
    }
}
