//! From the identified groups to `[plant]` keys: each group into one key, given the
//! config's geometry and the other factors of the group (never the geometry: A1R also
//! sets the torque trip).

use ehs_model::PlantParams;

use super::dead_time::PressureResult;
use super::estimate::Estimate;
use super::mechanics::MechanicsResult;

/// One `[plant]` key written from a group.
#[derive(Clone, Debug, PartialEq)]
pub struct Change {
    /// The key.
    pub key: &'static str,
    /// The input config's value.
    pub old: f64,
    /// The value written.
    pub new: f64,
    /// What it comes from, for the file's comment and the report.
    pub note: String,
}

/// The identified `[plant]`, the keys changed, and warnings.
#[derive(Clone, Debug, PartialEq)]
pub struct Update {
    /// `base` with the determined groups written in.
    pub plant: PlantParams,
    /// The dead time the identified model replays with (the fractional estimate), s.
    pub dead_time_fractional_s: f64,
    /// The keys written.
    pub changes: Vec<Change>,
    /// What could not be written as identified, and why.
    pub warnings: Vec<String>,
}

fn interval(e: &Estimate) -> String {
    format!(
        "{} = {:.5e} {} +- {:.2e} (95 %)",
        e.name, e.value, e.unit, e.half_width
    )
}

/// Rounds to 6 significant digits (no estimate is better than 1e-4 relative).
fn round6(x: f64) -> f64 {
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// The `[plant]` keys a group may be written into.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Key {
    J,
    B,
    GravityTorque,
    Kv,
    Ps,
    Ci,
    BetaE,
    DeadTime,
}

impl Key {
    fn name(self) -> &'static str {
        match self {
            Self::J => "J",
            Self::B => "B",
            Self::GravityTorque => "gravity_torque",
            Self::Kv => "Kv",
            Self::Ps => "Ps",
            Self::Ci => "Ci",
            Self::BetaE => "beta_e",
            Self::DeadTime => "dead_time_s",
        }
    }

    fn slot(self, p: &mut PlantParams) -> &mut f64 {
        match self {
            Self::J => &mut p.J,
            Self::B => &mut p.B,
            Self::GravityTorque => &mut p.gravity_torque,
            Self::Kv => &mut p.Kv,
            Self::Ps => &mut p.Ps,
            Self::Ci => &mut p.Ci,
            Self::BetaE => &mut p.beta_e,
            Self::DeadTime => &mut p.dead_time_s,
        }
    }
}

/// Writes `new` (rounded) into `key` of `up.plant` and records the change.
fn set(up: &mut Update, key: Key, new: f64, e: &Estimate, how: &str) {
    let slot = key.slot(&mut up.plant);
    let old = *slot;
    *slot = round6(new);
    let new = *slot;
    up.changes.push(Change {
        key: key.name(),
        old,
        new,
        note: format!("{}{how}", interval(e)),
    });
}

/// Writes each determined group of `mech` and `press` into its key of `base`; the dead
/// time rounded to whole periods of `period_s`.
pub fn apply(
    base: &PlantParams,
    mech: &MechanicsResult,
    press: &PressureResult,
    period_s: f64,
) -> Update {
    let d = base.derived();
    let e2 = base.eta * base.eta;
    let mut up = Update {
        plant: base.clone(),
        dead_time_fractional_s: base.dead_time_s,
        changes: Vec::new(),
        warnings: Vec::new(),
    };
    let [a, b, c] = &mech.groups;
    let j = if a.determined {
        d.a1r / a.value
    } else {
        base.J
    };
    if a.determined {
        set(&mut up, Key::J, j, a, " with A1R from the geometry");
    }
    if b.determined {
        set(&mut up, Key::B, b.value * j, b, " times J");
    }
    if c.determined {
        set(&mut up, Key::GravityTorque, c.value * j, c, " times J");
    }
    let [kh, ctp, g, ps] = &press.groups;
    if g.determined {
        let kv = g.value * base.rho.sqrt() / (base.Cd * base.w);
        set(
            &mut up,
            Key::Kv,
            kv,
            g,
            " = Cd w Kv / sqrt(rho), Cd, w, rho kept",
        );
    }
    if ps.determined {
        set(
            &mut up,
            Key::Ps,
            ps.value,
            ps,
            " (from the orifice's square root)",
        );
    }
    if ctp.determined {
        // Ctp = (1 + eta)/(1 + eta^3) Ci + Ce/(1 + eta^2), Ce kept.
        let ci = (ctp.value - base.Ce / (1.0 + e2)) * (1.0 + e2 * base.eta) / (1.0 + base.eta);
        if ci >= 0.0 {
            set(&mut up, Key::Ci, ci, ctp, ", Ce kept");
        } else {
            up.warnings.push(format!(
                "leakage Ctp = {:.3e} m^3/(s Pa) is below the config's external part Ce/(1+eta^2) \
                 = {:.3e}: Ci not written (lower Ce by hand if the rig's external leakage is smaller)",
                ctp.value,
                base.Ce / (1.0 + e2)
            ));
        }
    }
    if kh.determined {
        let beta_e = kh.value * base.Vt / (2.0 * (1.0 + e2));
        set(
            &mut up,
            Key::BetaE,
            beta_e,
            kh,
            " = 2 (1 + eta^2) beta_e / Vt, Vt kept",
        );
    }
    let tau = &press.dead_time;
    if tau.determined {
        let whole = (tau.value / period_s).round() * period_s;
        let how = format!(
            " = {:.2} ms; written rounded to whole control periods ({} ms: the controller \
             compensates whole periods)",
            tau.value * 1e3,
            period_s * 1e3
        );
        set(&mut up, Key::DeadTime, whole, tau, &how);
    }
    up.dead_time_fractional_s = if tau.determined {
        tau.value
    } else {
        base.dead_time_s
    };
    up
}
