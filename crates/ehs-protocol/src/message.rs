//! Typed messages in physical units, and the value tables they use.

use crate::stream::Stream;

/// Declares a `u8` wire enum with `ALL`, `raw()` and `from_raw()`.
macro_rules! wire_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $value:literal, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $value, )+
        }

        impl $name {
            /// Every value of the table, in wire order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// The value as sent on the wire.
            pub const fn raw(self) -> u8 {
                self as u8
            }

            /// The value for a wire byte, `None` for a reserved value.
            pub const fn from_raw(raw: u8) -> Option<Self> {
                match raw {
                    $( $value => Some(Self::$variant), )+
                    _ => None,
                }
            }
        }
    };
}

wire_enum! {
    /// Valve node operating mode commanded by the controller (CiA 408 style).
    /// Wire: high nibble of byte 1 of `ValveCommand`; 4..=15 are reserved.
    pub enum ValveMode {
        /// Output stage off, spool in its hydraulic fail-safe position.
        /// The set point must be zero.
        Disabled = 0,
        /// Drive the commanded coil current.
        Active = 1,
        /// Hold the spool in the node's configured hold position (joint
        /// hydraulically locked), ignoring the set point, which must be zero.
        Hold = 2,
        /// Acknowledge the node's latched faults (e.g. deadman). Outputs stay
        /// as in `Disabled`; the set point must be zero. Never energises.
        FaultReset = 3,
    }
}

wire_enum! {
    /// State of a node: sent in heartbeats, and as the controller's
    /// supervisor state in every `ValveCommand`. 8..=255 are reserved.
    pub enum NodeState {
        /// Starting up; outputs de-energised.
        Boot = 0,
        /// Ready, outputs de-energised; needs an explicit arm to run.
        Disarmed = 1,
        /// Arm requested; collecting valid sensor frames, still de-energised.
        Arming = 2,
        /// Closed-loop control running.
        Running = 3,
        /// Holding position under closed-loop control.
        Holding = 4,
        /// Controlled stop (category 1 ramp) in progress.
        Stopping = 5,
        /// Latched fault; de-energised.
        Fault = 6,
        /// Emergency stop latched; de-energised.
        EStop = 7,
    }
}

wire_enum! {
    /// Who raised an emergency stop. Each source has its own CAN ID; the
    /// source byte must match it. 0 and 5..=255 are reserved.
    pub enum EStopSource {
        /// The hardware e-stop button node.
        ExternalButton = 1,
        /// The operator, through `ehsctl`.
        Operator = 2,
        /// The controller daemon `ehsd`.
        Controller = 3,
        /// The valve/joint node.
        JointNode = 4,
    }
}

wire_enum! {
    /// Why an emergency stop was raised. 0 and 12..=255 are reserved.
    pub enum EStopCause {
        /// Explicit operator request.
        OperatorRequest = 1,
        /// The e-stop button was pressed.
        ButtonPressed = 2,
        /// Sensor frames stopped arriving in time.
        SensorTimeout = 3,
        /// Valve commands stopped arriving in time (deadman).
        CommandTimeout = 4,
        /// Too many frames with a bad CRC.
        CrcErrors = 5,
        /// Too many alive-counter sequence errors.
        SequenceErrors = 6,
        /// A hard (trip) limit was crossed.
        LimitTrip = 7,
        /// Implausible sensor values.
        ImplausibleSensor = 8,
        /// Control deadlines missed.
        DeadlineMiss = 9,
        /// A peer's heartbeat was lost.
        HeartbeatLost = 10,
        /// Internal fault of the sending node.
        InternalFault = 11,
    }
}

/// A node that sends heartbeats and emergency frames. It is implied by the
/// frame's CAN ID and not repeated in the payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// The controller daemon `ehsd`.
    Controller,
    /// The valve/joint node.
    Joint,
}

/// A 16-bit fault code. 0 means no fault; 0x1000..=0x1FFF are raised by the
/// controller, 0x2000..=0x2FFF by the joint node; the rest is reserved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FaultCode(pub u16);

/// Declares the named fault codes and `FaultCode::name`.
macro_rules! fault_codes {
    ( $( $(#[$meta:meta])* $name:ident = $value:literal, )+ ) => {
        impl FaultCode {
            $( $(#[$meta])* pub const $name: Self = Self($value); )+

            /// The constant's name (also the DBC value description), `None`
            /// for a code without a name.
            pub const fn name(self) -> Option<&'static str> {
                match self.0 {
                    $( $value => Some(stringify!($name)), )+
                    _ => None,
                }
            }
        }
    };
}

fault_codes! {
    /// No fault (in `Emergency`: all faults cleared).
    NONE = 0x0000,
    /// Controller: sensor frames timed out.
    CTRL_SENSOR_TIMEOUT = 0x1001,
    /// Controller: streak of sensor frames with a bad CRC.
    CTRL_SENSOR_CRC = 0x1002,
    /// Controller: sensor alive-counter sequence error.
    CTRL_SENSOR_SEQUENCE = 0x1003,
    /// Controller: implausible sensor value.
    CTRL_SENSOR_IMPLAUSIBLE = 0x1004,
    /// Controller: control deadlines missed.
    CTRL_DEADLINE_MISS = 0x1005,
    /// Controller: a trip limit was crossed.
    CTRL_LIMIT_TRIP = 0x1006,
    /// Controller: tracking error too large.
    CTRL_TRACKING_ERROR = 0x1007,
    /// Controller: emergency stop received or raised.
    CTRL_ESTOP = 0x1008,
    /// Controller: the joint node's heartbeat was lost.
    CTRL_HEARTBEAT_LOST = 0x1009,
    /// Controller: CAN bus-off or interface down.
    CTRL_BUS_FAULT = 0x100A,
    /// Joint node: valve commands timed out (deadman latched).
    JOINT_COMMAND_TIMEOUT = 0x2001,
    /// Joint node: streak of commands with a bad CRC.
    JOINT_COMMAND_CRC = 0x2002,
    /// Joint node: command rejected (inverse mismatch, reserved value).
    JOINT_COMMAND_INVALID = 0x2003,
    /// Joint node: angle sensor fault.
    JOINT_ANGLE_SENSOR = 0x2004,
    /// Joint node: pressure sensor fault.
    JOINT_PRESSURE_SENSOR = 0x2005,
    /// Joint node: valve output stage fault (coil open/short, current error).
    JOINT_VALVE_OUTPUT = 0x2006,
    /// Joint node: emergency stop received or raised.
    JOINT_ESTOP = 0x2007,
    /// Joint node: the controller's heartbeat was lost.
    JOINT_HEARTBEAT_LOST = 0x2008,
}

/// Controller -> valve node, every command period (default 1 ms).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveCommand {
    /// Requested valve mode.
    pub mode: ValveMode,
    /// Coil current set point, A. Must be within ±`rated_current_a`, and
    /// exactly zero unless `mode` is `Active`.
    pub current_a: f64,
    /// Time to live, ms (1..=255): the node applies this set point for at
    /// most this long after reception, then goes fail-safe on its own.
    pub ttl_ms: u8,
    /// The controller's supervisor state. `Active` mode is only accepted with
    /// `Running`, `Holding` or `Stopping`.
    pub supervisor: NodeState,
}

/// Status bits of a sensor frame (high nibble of byte 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct SensorStatus {
    /// Bit 4: the node's command deadman tripped; latched until `FaultReset`.
    pub deadman_latched: bool,
    /// Bit 5: the angle sensor reports a fault.
    pub angle_fault: bool,
    /// Bit 6: a pressure sensor reports a fault.
    pub pressure_fault: bool,
    /// Bit 7: the valve output stage reports a fault.
    pub valve_fault: bool,
}

impl SensorStatus {
    pub(crate) fn to_nibble(self) -> u8 {
        u8::from(self.deadman_latched)
            | u8::from(self.angle_fault) << 1
            | u8::from(self.pressure_fault) << 2
            | u8::from(self.valve_fault) << 3
    }

    pub(crate) fn from_nibble(nibble: u8) -> Self {
        Self {
            deadman_latched: nibble & 0x1 != 0,
            angle_fault: nibble & 0x2 != 0,
            pressure_fault: nibble & 0x4 != 0,
            valve_fault: nibble & 0x8 != 0,
        }
    }
}

/// Joint node -> controller, every sensor period (default 1 ms).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorFrame {
    /// Node status bits.
    pub status: SensorStatus,
    /// Joint angle, rad (±3.2767, 1e-4 rad resolution); `None` = invalid.
    pub angle_rad: Option<f64>,
    /// Pressure in chamber 1, Pa (0..=65.534 MPa, 1 kPa resolution);
    /// `None` = not available.
    pub p1_pa: Option<f64>,
    /// Pressure in chamber 2, Pa (as `p1_pa`).
    pub p2_pa: Option<f64>,
}

/// Emergency stop, from any source to all nodes: sent on the event, repeated,
/// then periodically while engaged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EStop {
    /// Who raised it; selects the CAN ID.
    pub source: EStopSource,
    /// Why.
    pub cause: EStopCause,
    /// `true` while the source requests the stop; `false` announces that the
    /// source released its request. Receivers latch the stop either way:
    /// a release only permits a later explicit re-arm.
    pub engaged: bool,
}

/// Periodic node status (default every 20 ms).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Heartbeat {
    /// Sending node; selects the CAN ID.
    pub node: Node,
    /// Node state.
    pub state: NodeState,
    /// Latched fault, `FaultCode::NONE` if none.
    pub fault: FaultCode,
    /// Bad-CRC frames received on all protected streams since boot,
    /// modulo 256 (compare successive heartbeats).
    pub bad_crc_count: u8,
    /// Frames lost per the alive counters since boot, modulo 256.
    pub lost_count: u8,
    /// Repeated and wrong-sequence frames since boot, modulo 256.
    pub sequence_error_count: u8,
    /// The node's CAN controller is error-passive (TEC or REC above 127).
    pub error_passive: bool,
}

/// Fault event (sent once per raised fault).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Emergency {
    /// Sending node; selects the CAN ID.
    pub node: Node,
    /// The fault raised; `FaultCode::NONE` announces that all faults were
    /// cleared (which never re-energises anything).
    pub fault: FaultCode,
    /// Fault-specific data, little-endian as the sender defines it.
    pub data: [u8; 4],
}

/// Any protocol message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    /// Valve set point and mode.
    ValveCommand(ValveCommand),
    /// Joint angle and pressures.
    Sensor(SensorFrame),
    /// Emergency stop.
    EStop(EStop),
    /// Node status.
    Heartbeat(Heartbeat),
    /// Fault event.
    Emergency(Emergency),
}

impl Message {
    /// The stream (and so the CAN ID and data ID list) this message is sent on.
    pub fn stream(&self) -> Stream {
        match self {
            Self::ValveCommand(_) => Stream::ValveCommand,
            Self::Sensor(_) => Stream::Sensor,
            Self::EStop(e) => match e.source {
                EStopSource::ExternalButton => Stream::EStopButton,
                EStopSource::Operator => Stream::EStopOperator,
                EStopSource::Controller => Stream::EStopController,
                EStopSource::JointNode => Stream::EStopJoint,
            },
            Self::Heartbeat(h) => match h.node {
                Node::Controller => Stream::HeartbeatController,
                Node::Joint => Stream::HeartbeatJoint,
            },
            Self::Emergency(e) => match e.node {
                Node::Controller => Stream::EmergencyController,
                Node::Joint => Stream::EmergencyJoint,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_enums_round_trip_and_reject_reserved() {
        for &m in ValveMode::ALL {
            assert_eq!(ValveMode::from_raw(m.raw()), Some(m));
        }
        assert_eq!(ValveMode::from_raw(4), None);
        assert_eq!(NodeState::from_raw(8), None);
        assert_eq!(EStopSource::from_raw(0), None);
        assert_eq!(EStopCause::from_raw(0), None);
        assert_eq!(EStopCause::from_raw(12), None);
        assert_eq!(NodeState::ALL.len(), 8);
    }

    #[test]
    fn fault_code_names() {
        assert_eq!(FaultCode::JOINT_ESTOP.name(), Some("JOINT_ESTOP"));
        assert_eq!(FaultCode(0x1001), FaultCode::CTRL_SENSOR_TIMEOUT);
        assert_eq!(FaultCode(0x3000).name(), None);
    }

    #[test]
    fn sensor_status_nibble_round_trips() {
        for nibble in 0..16 {
            assert_eq!(SensorStatus::from_nibble(nibble).to_nibble(), nibble);
        }
        let s = SensorStatus {
            pressure_fault: true,
            ..SensorStatus::default()
        };
        assert_eq!(s.to_nibble(), 0b0100);
    }
}
