//! Fault kinds, their codes, stop categories and reasons.

use serde::Serialize;

/// How the valve is brought to rest (IEC 60204-1 stop categories).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum StopCategory {
    /// Remove energy at once: zero current, spool to its fail-safe position. Used when
    /// feedback or timing cannot be trusted.
    Cat0,
    /// Controlled stop: ramp the current to zero, then remove energy. Used on a limit
    /// trip with healthy sensors.
    Cat1,
}

/// Everything that can stop the joint. Each kind has a fixed code, category and reason.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum FaultKind {
    /// No usable sensor frame for longer than the sensor timeout.
    SensorTimeout,
    /// A sensor value is NaN, out of range, or changes faster than physically possible.
    SensorImplausible,
    /// Several consecutive sensor frames failed the CRC or sequence check.
    SensorCorrupt,
    /// The joint node reports a latched fault (deadman, sensor or valve fault).
    JointFault,
    /// The joint node's heartbeat stopped.
    JointHeartbeatLost,
    /// The CAN controller went bus-off or the interface went down.
    BusOff,
    /// The CAN controller went error-passive.
    BusErrorPassive,
    /// Consecutive control deadlines were missed.
    Overrun,
    /// The Smith predictor's model no longer matches the measurement.
    PredictorDivergence,
    /// The tracking error exceeded its bound.
    TrackingError,
    /// An online estimate of the plant (flow gain, supply pressure, inertia) left its
    /// plausible range: a reversed, stuck or disconnected valve, never adapted to.
    EstimateImplausible,
    /// The angle crossed a hard limit.
    AngleLimit,
    /// The speed exceeded its limit.
    VelocityLimit,
    /// A chamber pressure exceeded its limit.
    PressureLimit,
    /// The hydraulic torque exceeded its limit.
    TorqueLimit,
    /// Emergency stop requested by the operator (`ehsctl estop`).
    EStopOperator,
    /// Emergency stop frame received on the bus.
    EStopBus,
    /// The daemon is shutting down (SIGTERM/SIGINT): a controlled stop.
    Shutdown,
    /// Another joint of the exoskeleton stopped in category 1 (its fault's value: that
    /// joint's index in the configuration's order): this one stops under control too.
    OtherJointControlledStop,
    /// Another joint of the exoskeleton stopped in category 0, or was e-stopped (the
    /// value: that joint's index): this one removes energy at once too.
    OtherJointImmediateStop,
}

impl FaultKind {
    /// All kinds (for tables and tests).
    pub const ALL: &'static [Self] = &[
        Self::SensorTimeout,
        Self::SensorImplausible,
        Self::SensorCorrupt,
        Self::JointFault,
        Self::JointHeartbeatLost,
        Self::BusOff,
        Self::BusErrorPassive,
        Self::Overrun,
        Self::PredictorDivergence,
        Self::TrackingError,
        Self::EstimateImplausible,
        Self::AngleLimit,
        Self::VelocityLimit,
        Self::PressureLimit,
        Self::TorqueLimit,
        Self::EStopOperator,
        Self::EStopBus,
        Self::Shutdown,
        Self::OtherJointControlledStop,
        Self::OtherJointImmediateStop,
    ];

    /// The kind whose [`code`](Self::code) is `code`, if any.
    pub fn from_code(code: u16) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.code() == code)
    }

    /// The stable numeric code, as logged and reported (`E1xx` sensing and bus, `E2xx`
    /// timing and model, `E3xx` limits, `E4xx` emergency stops and shutdown, `E5xx`
    /// another joint's stop).
    pub const fn code(self) -> u16 {
        match self {
            Self::SensorTimeout => 101,
            Self::SensorImplausible => 102,
            Self::SensorCorrupt => 103,
            Self::JointFault => 104,
            Self::JointHeartbeatLost => 105,
            Self::BusOff => 106,
            Self::BusErrorPassive => 107,
            Self::Overrun => 201,
            Self::PredictorDivergence => 202,
            Self::TrackingError => 203,
            Self::EstimateImplausible => 204,
            Self::AngleLimit => 301,
            Self::VelocityLimit => 302,
            Self::PressureLimit => 303,
            Self::TorqueLimit => 304,
            Self::EStopOperator => 401,
            Self::EStopBus => 402,
            Self::Shutdown => 403,
            Self::OtherJointControlledStop => 501,
            Self::OtherJointImmediateStop => 502,
        }
    }

    /// The stop category: 0 when feedback or timing cannot be trusted, or the valve
    /// itself (an implausible estimate: reversed or stuck) cannot be trusted with a ramp;
    /// 1 when the sensors are healthy and a controlled ramp is safe.
    pub const fn category(self) -> StopCategory {
        match self {
            Self::SensorTimeout
            | Self::SensorImplausible
            | Self::SensorCorrupt
            | Self::JointFault
            | Self::JointHeartbeatLost
            | Self::BusOff
            | Self::BusErrorPassive
            | Self::Overrun
            | Self::EstimateImplausible
            | Self::EStopOperator
            | Self::EStopBus
            | Self::OtherJointImmediateStop => StopCategory::Cat0,
            Self::PredictorDivergence
            | Self::TrackingError
            | Self::AngleLimit
            | Self::VelocityLimit
            | Self::PressureLimit
            | Self::TorqueLimit
            | Self::Shutdown
            | Self::OtherJointControlledStop => StopCategory::Cat1,
        }
    }

    /// True for emergency stops (latched as e-stopped rather than faulted).
    pub const fn is_estop(self) -> bool {
        matches!(self, Self::EStopOperator | Self::EStopBus)
    }

    /// True for the stops one joint's fault imposes on the others (`E5xx`).
    pub const fn is_other_joint(self) -> bool {
        matches!(
            self,
            Self::OtherJointControlledStop | Self::OtherJointImmediateStop
        )
    }

    /// The kind that stops the other joints when one stops in `category`: a controlled
    /// stop, or an immediate one if the faulted joint's was (whichever is stricter).
    pub const fn other_joint(category: StopCategory) -> Self {
        match category {
            StopCategory::Cat0 => Self::OtherJointImmediateStop,
            StopCategory::Cat1 => Self::OtherJointControlledStop,
        }
    }

    /// A one-line reason for logs and `ehsctl status`.
    pub const fn reason(self) -> &'static str {
        match self {
            Self::SensorTimeout => "no valid sensor frame within the sensor timeout",
            Self::SensorImplausible => "implausible sensor value (NaN, out of range or too fast)",
            Self::SensorCorrupt => "consecutive corrupted or out-of-sequence sensor frames",
            Self::JointFault => "the joint node reports a latched fault",
            Self::JointHeartbeatLost => "the joint node's heartbeat stopped",
            Self::BusOff => "CAN bus-off or interface down",
            Self::BusErrorPassive => "CAN controller error-passive",
            Self::Overrun => "consecutive control deadlines missed",
            Self::PredictorDivergence => "Smith predictor diverged from the measurement",
            Self::TrackingError => "tracking error beyond its bound",
            Self::EstimateImplausible => {
                "online plant estimate outside its plausible range (reversed or stuck valve?)"
            }
            Self::AngleLimit => "joint angle beyond a hard limit",
            Self::VelocityLimit => "joint speed beyond its limit",
            Self::PressureLimit => "chamber pressure beyond its limit",
            Self::TorqueLimit => "hydraulic torque beyond its limit",
            Self::EStopOperator => "emergency stop by the operator",
            Self::EStopBus => "emergency stop frame on the bus",
            Self::Shutdown => "daemon shutting down",
            Self::OtherJointControlledStop => {
                "another joint stopped under control (value: its index): every joint stops"
            }
            Self::OtherJointImmediateStop => {
                "another joint stopped at once (value: its index): every joint stops"
            }
        }
    }
}

/// A detected fault: its kind and the value that tripped it (SI units: rad, rad/s, Pa,
/// N m, s, or a count; for an implausible estimate its ratio to the model's value; NaN
/// where no single value applies).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Fault {
    /// What happened.
    pub kind: FaultKind,
    /// The offending value.
    pub value: f64,
}

impl Fault {
    /// A fault of `kind` with the offending `value`.
    pub const fn new(kind: FaultKind, value: f64) -> Self {
        Self { kind, value }
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let cat = match self.kind.category() {
            StopCategory::Cat0 => 0,
            StopCategory::Cat1 => 1,
        };
        write!(
            f,
            "E{} {:?} (category {cat}): {}",
            self.kind.code(),
            self.kind,
            self.kind.reason()
        )?;
        if self.value.is_finite() {
            write!(f, " [value {}]", self.value)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_unique_and_every_kind_has_a_reason() {
        let mut codes: Vec<u16> = FaultKind::ALL.iter().map(|k| k.code()).collect();
        codes.sort_unstable();
        codes.dedup();
        assert_eq!(codes.len(), FaultKind::ALL.len());
        assert!(FaultKind::ALL.iter().all(|k| !k.reason().is_empty()));
        for &k in FaultKind::ALL {
            assert_eq!(FaultKind::from_code(k.code()), Some(k));
        }
        assert_eq!(FaultKind::from_code(0), None);
    }

    #[test]
    fn untrusted_feedback_is_category_0_and_limits_category_1() {
        assert_eq!(FaultKind::SensorTimeout.category(), StopCategory::Cat0);
        assert_eq!(FaultKind::Overrun.category(), StopCategory::Cat0);
        assert_eq!(FaultKind::BusOff.category(), StopCategory::Cat0);
        // A reversed or stuck valve must not be ramped: energy off at once.
        assert_eq!(
            FaultKind::EstimateImplausible.category(),
            StopCategory::Cat0
        );
        assert_eq!(FaultKind::EstimateImplausible.code(), 204);
        assert_eq!(FaultKind::AngleLimit.category(), StopCategory::Cat1);
        assert_eq!(FaultKind::TorqueLimit.category(), StopCategory::Cat1);
    }

    #[test]
    fn another_joints_stop_is_as_strict_as_its_own_and_never_weaker_than_category_1() {
        for &k in FaultKind::ALL {
            let imposed = FaultKind::other_joint(k.category());
            assert!(imposed.is_other_joint());
            assert_eq!(imposed.category(), k.category(), "{k:?}");
            assert!(!imposed.is_estop());
        }
        assert_eq!(FaultKind::OtherJointControlledStop.code(), 501);
        assert_eq!(FaultKind::OtherJointImmediateStop.code(), 502);
        let s = Fault::new(FaultKind::OtherJointImmediateStop, 1.0).to_string();
        assert!(
            s.starts_with("E502 OtherJointImmediateStop (category 0)"),
            "{s}"
        );
    }

    #[test]
    fn display_names_code_category_and_value() {
        let s = Fault::new(FaultKind::VelocityLimit, 4.5).to_string();
        assert_eq!(
            s,
            "E302 VelocityLimit (category 1): joint speed beyond its limit [value 4.5]"
        );
    }
}
