//! The controller's online plant estimates as the telemetry carries them: `Copy`, fixed
//! size, taken on the control thread every period without allocating.

use ehs_control::{Estimates, Implausible};
use serde::Serialize;

/// Which online estimate left its plausible range.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[repr(u8)]
pub enum ImplausibleCode {
    /// Every estimate is plausible.
    #[default]
    None = 0,
    /// The flow gain (relative to the model's).
    FlowGain = 1,
    /// The supply pressure (relative to the model's).
    Supply = 2,
    /// The inertia (relative to the model's).
    Inertia = 3,
}

impl ImplausibleCode {
    /// The name in the telemetry CSV and `ehsctl status` (empty for `None`).
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "",
            Self::FlowGain => "flow_gain",
            Self::Supply => "supply",
            Self::Inertia => "inertia",
        }
    }
}

/// One period's online estimates (NaN where the controller estimates nothing: the
/// non-adaptive laws, or adaptation off).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EstimateRecord {
    /// The dead time the predictor compensates, s.
    pub dead_time_s: f64,
    /// The flow gain, relative to the nominal model's (1: as configured).
    pub flow_gain_ratio: f64,
    /// The supply pressure, Pa.
    pub supply_pa: f64,
    /// Inertia, kg m^2.
    pub inertia_kg_m2: f64,
    /// Damping, N m s/rad.
    pub damping_nm_s_rad: f64,
    /// Gravity torque amplitude, N m.
    pub gravity_torque_nm: f64,
    /// Constant external torque, N m (positive towards positive angles).
    pub external_torque_nm: f64,
    /// The dead-time estimate sits at an end of its search band.
    pub dead_time_at_limit: bool,
    /// The estimate outside its plausible range, if any (never applied).
    pub implausible: ImplausibleCode,
    /// Its value, relative to the model's (NaN if none).
    pub implausible_ratio: f64,
}

impl Default for EstimateRecord {
    fn default() -> Self {
        Self::from(Estimates::default())
    }
}

impl From<Estimates> for EstimateRecord {
    fn from(e: Estimates) -> Self {
        let (implausible, implausible_ratio) = match e.implausible {
            None => (ImplausibleCode::None, f64::NAN),
            Some(Implausible::FlowGain(r)) => (ImplausibleCode::FlowGain, r),
            Some(Implausible::Supply(r)) => (ImplausibleCode::Supply, r),
            Some(Implausible::Inertia(r)) => (ImplausibleCode::Inertia, r),
        };
        Self {
            dead_time_s: e.dead_time_s,
            flow_gain_ratio: e.flow_gain,
            supply_pa: e.supply_pressure_pa,
            inertia_kg_m2: e.inertia_kg_m2,
            damping_nm_s_rad: e.damping_nm_s_rad,
            gravity_torque_nm: e.gravity_torque_nm,
            external_torque_nm: e.external_torque_nm,
            dead_time_at_limit: e.dead_time_at_limit,
            implausible,
            implausible_ratio,
        }
    }
}

impl EstimateRecord {
    /// The implausible estimate, if any.
    pub fn implausible(&self) -> Option<Implausible> {
        let r = self.implausible_ratio;
        match self.implausible {
            ImplausibleCode::None => None,
            ImplausibleCode::FlowGain => Some(Implausible::FlowGain(r)),
            ImplausibleCode::Supply => Some(Implausible::Supply(r)),
            ImplausibleCode::Inertia => Some(Implausible::Inertia(r)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_implausible_estimate_keeps_which_and_its_value() {
        let r = EstimateRecord::from(Estimates {
            implausible: Some(Implausible::FlowGain(-0.8)),
            ..Estimates::default()
        });
        assert_eq!(r.implausible, ImplausibleCode::FlowGain);
        assert_eq!(r.implausible_ratio, -0.8);
        assert_eq!(r.implausible(), Some(Implausible::FlowGain(-0.8)));
        assert_eq!(
            r.implausible().map(|i| i.to_string()).as_deref(),
            Some("flow gain -0.800 of the model's")
        );
        let none = EstimateRecord::default();
        assert_eq!(none.implausible, ImplausibleCode::None);
        assert!(none.dead_time_s.is_nan());
    }
}
