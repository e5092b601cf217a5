//! `[sim]`: the sim backend's joint when it is not the controller's model: its `[plant]`
//! from another file, and valve faults injected for tests and demonstrations.

use std::path::Path;

use ehs_model::PlantParams;
use serde::Deserialize;

use crate::{Backend, Config};

/// Latest injection time accepted, s (about 11.6 days).
const MAX_INJECTION_S: f64 = 1.0e6;

/// `[sim]`: only with `[bus] backend = "sim"`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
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
    pub fn validate(&self, backend: Backend) -> Result<(), (&'static str, String)> {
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
            return Err((
                key,
                "only for [bus] backend = \"sim\" (it sets up the simulated joint; a real \
                 joint is what it is)"
                    .into(),
            ));
        }
        if self.plant_file.trim() != self.plant_file {
            return Err((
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
                return Err((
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
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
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
