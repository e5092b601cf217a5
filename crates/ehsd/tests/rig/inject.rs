//! The injection layer on the memory bus: a [`CanBus`] in front of the controller that
//! drops and rewrites what the joint node sends, for the faults a real node does not
//! produce on cue (a node gone silent, lost heartbeats, a heartbeat state, one bad
//! sensor frame, a sensor reading pushed off the joint's angle). Rewritten frames keep
//! their alive counter and are sealed again, so that only the content is wrong, never
//! the protocol. Allocation-free.

use ehs_can::{BusError, BusState, CanBus, Frame};
use ehs_protocol::{Message, NodeState, ProtocolConfig, SensorFrame, decode, encode};

/// What the layer does to the joint's frames now.
#[derive(Clone, Copy, Debug, Default)]
pub struct Faults {
    /// Drop everything the joint sends.
    pub silent: bool,
    /// Drop the joint's heartbeats.
    pub no_heartbeats: bool,
    /// The state the joint's heartbeats report instead of its own.
    pub joint_state: Option<NodeState>,
    /// The next sensor frame's content instead of the joint's.
    pub next_sensor: Option<SensorFrame>,
    /// Added to every sensor frame's angle (the joint pushed off the reference by an
    /// outside torque), rad.
    pub angle_offset_rad: f64,
}

/// The controller's bus `B` with the [`Faults`] applied to what it receives.
pub struct Inject<B> {
    inner: B,
    cfg: ProtocolConfig,
    /// The faults in force.
    pub faults: Faults,
}

impl<B: CanBus> Inject<B> {
    /// `inner`, passing everything until `faults` are set.
    pub fn new(inner: B, cfg: &ProtocolConfig) -> Self {
        Self {
            inner,
            cfg: *cfg,
            faults: Faults::default(),
        }
    }

    /// The frame the controller gets for `frame` (`None`: dropped).
    fn transform(&mut self, frame: Frame) -> Option<Frame> {
        let f = &mut self.faults;
        let Ok((message, counter)) = decode(&frame, &self.cfg) else {
            return Some(frame);
        };
        let rewritten = match message {
            _ if f.silent => return None,
            Message::Heartbeat(_) if f.no_heartbeats => return None,
            Message::Heartbeat(h) => match f.joint_state {
                Some(state) => Message::Heartbeat(ehs_protocol::Heartbeat { state, ..h }),
                None => return Some(frame),
            },
            Message::Sensor(s) => match f.next_sensor.take() {
                Some(replaced) => Message::Sensor(replaced),
                None if f.angle_offset_rad == 0.0 => return Some(frame),
                None => Message::Sensor(SensorFrame {
                    angle_rad: s.angle_rad.map(|a| a + f.angle_offset_rad),
                    ..s
                }),
            },
            _ => return Some(frame),
        };
        let raw = encode(&rewritten, counter, &self.cfg).expect("a decoded frame re-encodes");
        Some(Frame::from_array(raw.id, raw.data))
    }
}

impl<B: CanBus> CanBus for Inject<B> {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        while let Some(frame) = self.inner.try_recv()? {
            if let Some(frame) = self.transform(frame) {
                return Ok(Some(frame));
            }
        }
        Ok(None)
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)
    }

    fn state(&self) -> BusState {
        self.inner.state()
    }
}
