//! The protocol's message streams: one per CAN ID and joint.

/// One E2E-protected message stream: one CAN ID, one transmitter, one alive
/// counter sequence and one data ID list. A [per-node](Self::is_per_node)
/// stream exists once per joint (node id) on a bus, each copy with its own
/// CAN ID and data ID list; a shared one exists once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stream {
    /// E-stop from the external button node.
    EStopButton,
    /// E-stop from the operator tool `ehsctl`.
    EStopOperator,
    /// E-stop from the controller `ehsd`.
    EStopController,
    /// E-stop from the valve/joint node.
    EStopJoint,
    /// Fault events from the controller.
    EmergencyController,
    /// Fault events from the joint node.
    EmergencyJoint,
    /// Valve commands, controller -> joint node.
    ValveCommand,
    /// Sensor frames, joint node -> controller.
    Sensor,
    /// Controller heartbeat.
    HeartbeatController,
    /// Joint node heartbeat.
    HeartbeatJoint,
}

impl Stream {
    /// Every stream, in default-ID (priority) order.
    pub const ALL: [Self; 10] = [
        Self::EStopButton,
        Self::EStopOperator,
        Self::EStopController,
        Self::EStopJoint,
        Self::EmergencyController,
        Self::EmergencyJoint,
        Self::ValveCommand,
        Self::Sensor,
        Self::HeartbeatController,
        Self::HeartbeatJoint,
    ];

    /// The message name used in `config/ehs.dbc` and in logs: node id 1's
    /// (and a shared stream's); the DBC names the per-node streams of node
    /// ids 2..=4 with the suffix `_N2`..`_N4`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::EStopButton => "EStopButton",
            Self::EStopOperator => "EStopOperator",
            Self::EStopController => "EStopController",
            Self::EStopJoint => "EStopJoint",
            Self::EmergencyController => "EmergencyController",
            Self::EmergencyJoint => "EmergencyJoint",
            Self::ValveCommand => "ValveCommand",
            Self::Sensor => "Sensor",
            Self::HeartbeatController => "HeartbeatController",
            Self::HeartbeatJoint => "HeartbeatJoint",
        }
    }

    /// Whether every joint (node id) has its own copy of this stream, with
    /// its own CAN ID and data ID list (`docs/protocol.md`, "Joints"): all
    /// but the e-stops of the button and of the operator tool, which have
    /// one sender each for all joints and which every joint receives.
    pub const fn is_per_node(self) -> bool {
        !matches!(self, Self::EStopButton | Self::EStopOperator)
    }

    /// Whether this is one of the e-stop streams.
    pub const fn is_estop(self) -> bool {
        matches!(
            self,
            Self::EStopButton | Self::EStopOperator | Self::EStopController | Self::EStopJoint
        )
    }
}
