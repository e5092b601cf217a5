//! The controller's online plant estimates: the one type the control law returns, the
//! control thread's record carries, `ehsctl status` and the summary report and the
//! telemetry messages and CSV encode (`Copy`, fixed size: taken on the control thread
//! every period without allocating).

use serde::{Deserialize, Serialize};

use crate::nan_if_null;

/// An online estimate that left its plausible range: the joint is broken (a reversed,
/// stuck or disconnected valve, a lost link), not to be adapted to. In JSON
/// `{"estimate": "flow_gain", "ratio": -0.8}`; in the telemetry messages by its
/// [`code`](Implausible::code), in the CSV by its [`name`](Implausible::name).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "estimate", content = "ratio", rename_all = "snake_case")]
pub enum Implausible {
    /// The valve's flow gain at no load (gain times the square root of the relative
    /// supply), relative to the model's.
    FlowGain(f64),
    /// The supply pressure, relative to the model's.
    Supply(f64),
    /// The inertia, relative to the model's.
    Inertia(f64),
}

impl Implausible {
    /// The numeric code of the telemetry messages: 1 flow gain, 2 supply, 3 inertia (0
    /// is none: [`Implausible::code_of`]).
    pub fn code(self) -> u8 {
        match self {
            Self::FlowGain(_) => 1,
            Self::Supply(_) => 2,
            Self::Inertia(_) => 3,
        }
    }

    /// The code of `i`, 0 for none.
    pub fn code_of(i: Option<Self>) -> u8 {
        i.map_or(0, Self::code)
    }

    /// The name (the serde name, and the telemetry CSV's `implausible` column).
    pub fn name(self) -> &'static str {
        match self {
            Self::FlowGain(_) => "flow_gain",
            Self::Supply(_) => "supply",
            Self::Inertia(_) => "inertia",
        }
    }

    /// The estimate relative to the model's.
    pub fn ratio(self) -> f64 {
        match self {
            Self::FlowGain(r) | Self::Supply(r) | Self::Inertia(r) => r,
        }
    }
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::FlowGain(g) => write!(f, "flow gain {g:.3} of the model's"),
            Self::Inertia(r) => write!(f, "inertia {r:.3} of the model's"),
            Self::Supply(r) => write!(f, "supply pressure {r:.3} of the model's"),
        }
    }
}

/// What a controller estimates online about the plant: the ones it uses (the last
/// plausible ones). NaN (JSON `null`) where it estimates nothing (a law without
/// adaptation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimates {
    /// The dead time it compensates, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub dead_time_s: f64,
    /// The flow gain, relative to the nominal model's (1: as configured).
    #[serde(deserialize_with = "nan_if_null")]
    pub flow_gain_ratio: f64,
    /// The supply pressure, Pa.
    #[serde(deserialize_with = "nan_if_null")]
    pub supply_pa: f64,
    /// Inertia, kg m^2.
    #[serde(deserialize_with = "nan_if_null")]
    pub inertia_kg_m2: f64,
    /// Viscous damping, N m s/rad.
    #[serde(deserialize_with = "nan_if_null")]
    pub damping_nm_s_rad: f64,
    /// Gravity torque amplitude, N m.
    #[serde(deserialize_with = "nan_if_null")]
    pub gravity_torque_nm: f64,
    /// Constant external torque (a push), N m, positive towards positive angles.
    #[serde(deserialize_with = "nan_if_null")]
    pub external_torque_nm: f64,
    /// The dead-time estimate sits at an end of its search band: the true dead time may
    /// be beyond it.
    pub dead_time_at_limit: bool,
    /// An estimate outside its plausible range (never applied; a fault while running);
    /// `None` if all are plausible.
    pub implausible: Option<Implausible>,
}

impl Default for Estimates {
    fn default() -> Self {
        Self {
            dead_time_s: f64::NAN,
            flow_gain_ratio: f64::NAN,
            supply_pa: f64::NAN,
            inertia_kg_m2: f64::NAN,
            damping_nm_s_rad: f64::NAN,
            gravity_torque_nm: f64::NAN,
            external_torque_nm: f64::NAN,
            dead_time_at_limit: false,
            implausible: None,
        }
    }
}

impl Estimates {
    /// Whether the law estimates at all (only then the flags mean something).
    pub fn estimating(&self) -> bool {
        self.dead_time_s.is_finite()
    }
}
