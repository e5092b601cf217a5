//! The simulated joint node behind a bus, on a control loop's simulated time: `ehsd`'s
//! `sim` backend and the closed-loop mode of `ehs-node --bus memory`.
//!
//! Before every access to the bus the node runs the steps due before the current
//! simulated time. It therefore sees each frame the controller sent at its first step
//! after the sending, and in the order sent (the period's valve command, then the
//! heartbeat, emergency and e-stop frames, then a mid-period e-stop command), and the
//! controller receives the node's frames at its first bus access after they were sent:
//! the order and timing of a real bus, in lock-step. Simulated time moves only with the
//! loop's schedule, so a stall of the machine pauses plant and controller together.
//!
//! The loop drains the bus at each period's start and middle: the node's step at a
//! period's start sees that period's command, and the sensor frame it sends then is read
//! half a period later and used in the next period. The node's own dead time is
//! therefore one period shorter than the joint's: the loop sees exactly the joint's dead
//! time (`[plant] dead_time_s`, or the plant file's), as the offline simulation does.

use std::sync::Arc;
use std::time::Duration;

use ehs_can::{BusError, BusState, CanBus, Frame, MemoryBus, MemoryBusEnd};
use ehs_link::JointNodeLink;
use ehs_model::PlantParams;
use ehs_protocol::ProtocolConfig;
use ehs_rt::{SharedF64, SimulatedClock};
use rtrb::Producer;

use crate::faults::FaultConfig;
use crate::node::{JointNode, NodeError, NodeOptions, STEP};
use crate::record::{Logged, RecordingBus};
use crate::run::{TraceSink, step_traced};
use crate::valve_fault::ValveFaults;

/// Frames in flight each way; far more than one period's traffic.
const RING_FRAMES: usize = 512;

/// The simulated joint: its plant, where it starts, the faults injected, its step.
#[derive(Clone, Debug, PartialEq)]
pub struct SimJoint {
    /// The joint's plant; its `dead_time_s` is the dead time the control loop sees.
    pub plant: PlantParams,
    /// Where the joint starts, at rest holding gravity, rad.
    pub initial_angle_rad: f64,
    /// Valve faults (reversed, stuck) at simulated times since the joint started.
    pub valve_faults: ValveFaults,
    /// Faults injected into its transmissions.
    pub faults: FaultConfig,
    /// The node's step (`node::STEP` by default).
    pub step: Duration,
}

impl SimJoint {
    /// `plant` at rest at 0 rad, no fault, 100 us steps.
    pub fn new(plant: &PlantParams) -> Self {
        Self {
            plant: plant.clone(),
            initial_angle_rad: 0.0,
            valve_faults: ValveFaults::default(),
            faults: FaultConfig::default(),
            step: STEP,
        }
    }
}

/// Where the simulated node records what it receives and sends, and traces its plant.
#[derive(Debug, Default)]
pub struct SimOutputs {
    /// Every frame on the node's side, with its simulated time (`None`: not recorded).
    pub frames: Option<Producer<Logged>>,
    /// The true plant at every sensor tick.
    pub trace: TraceSink,
}

/// The controller's end of a bus with the simulated joint node on the other end.
pub struct SimBus {
    node: JointNode,
    link: JointNodeLink<RecordingBus<MemoryBusEnd>>,
    trace: TraceSink,
    controller: MemoryBusEnd,
    clock: SimulatedClock,
    step_ns: u64,
    /// Simulated time of the node's next step; set at the first bus access.
    next_step_ns: Option<u64>,
    /// The plant's true angle as of the last bus access, for the loop's record.
    truth: Arc<SharedF64>,
}

impl SimBus {
    /// The `joint` on `clock`: the control loop's simulated time, whose period is
    /// `period_s`. The node's first step is at the first bus access.
    pub fn new(
        joint: &SimJoint,
        cfg: &ProtocolConfig,
        period_s: f64,
        clock: SimulatedClock,
    ) -> Result<Self, NodeError> {
        Self::with_outputs(joint, cfg, period_s, clock, SimOutputs::default())
    }

    /// As [`new`](Self::new), recording and tracing into `outputs`.
    pub fn with_outputs(
        joint: &SimJoint,
        cfg: &ProtocolConfig,
        period_s: f64,
        clock: SimulatedClock,
        outputs: SimOutputs,
    ) -> Result<Self, NodeError> {
        let node_plant = PlantParams {
            dead_time_s: (joint.plant.dead_time_s - period_s).max(0.0),
            ..joint.plant.clone()
        };
        let options = NodeOptions {
            valve_faults: joint.valve_faults,
            faults: joint.faults,
            step: joint.step,
            ..NodeOptions::new(cfg, joint.initial_angle_rad)
        };
        let node = JointNode::new(&node_plant, cfg, &options)?;
        let (controller, node_end) = MemoryBus::pair(RING_FRAMES);
        let link = JointNodeLink::new(RecordingBus::new(node_end, outputs.frames), cfg)
            .map_err(|e| NodeError::Setting(format!("protocol: {e}")))?;
        let step_ns = u64::try_from(node.step_period().as_nanos())
            .map_err(|_| NodeError::Setting("node step out of range".into()))?;
        let truth = Arc::new(SharedF64::new(node.plant_state().theta_rad));
        Ok(Self {
            node,
            link,
            trace: outputs.trace,
            controller,
            clock,
            step_ns,
            next_step_ns: None,
            truth,
        })
    }

    /// The plant's true (undelayed) angle, rad, as of the last bus access (the node has
    /// run every step before it): simulator truth for the loop's record
    /// (`Core::set_truth`), never a measurement.
    pub fn truth(&self) -> Arc<SharedF64> {
        self.truth.clone()
    }

    /// The node.
    pub fn node(&self) -> &JointNode {
        &self.node
    }

    /// The node's link (its counters), on its recording bus.
    pub fn node_link(&self) -> &JointNodeLink<RecordingBus<MemoryBusEnd>> {
        &self.link
    }

    /// Trace rows lost because the ring was full.
    pub fn trace_lost(&self) -> u64 {
        self.trace.lost()
    }

    /// Stops recording and tracing, so that the writers finish.
    pub fn close_outputs(&mut self) {
        self.link.bus_mut().close();
        self.trace.close();
    }

    /// Runs the node's steps due before the current simulated time (allocation-free).
    fn run_node(&mut self) {
        let now_ns = self.clock.ns();
        let next_ns = self.next_step_ns.get_or_insert(now_ns);
        while *next_ns < now_ns {
            let now = Duration::from_nanos(*next_ns);
            step_traced(&mut self.node, &mut self.link, now, &mut self.trace);
            *next_ns += self.step_ns;
        }
        self.truth.store(self.node.plant_state().theta_rad);
    }
}

impl CanBus for SimBus {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        self.run_node();
        self.controller.try_recv()
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.run_node();
        self.controller.send(frame)
    }

    fn state(&self) -> BusState {
        self.controller.state()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_rt::Clock;

    fn frames(bus: &mut SimBus) -> usize {
        std::iter::from_fn(|| bus.try_recv().expect("bus")).count()
    }

    #[test]
    fn the_node_runs_from_the_first_access_up_to_the_current_simulated_time() {
        let plant = PlantParams::default();
        let cfg = ProtocolConfig::new(plant.rated_current);
        let clock = SimulatedClock::new(1_000_000);
        let mut bus =
            SimBus::new(&SimJoint::new(&plant), &cfg, 1e-3, clock.clone()).expect("joint");
        // The node starts at the first access: nothing is due yet.
        assert_eq!(frames(&mut bus), 0);
        // Half a period later its first step (at 1 ms) has sent a sensor frame, and
        // nothing more happens until simulated time moves (a stall changes nothing).
        clock.sleep_until_ns(1_500_000).expect("sim");
        assert!(frames(&mut bus) >= 1);
        assert_eq!(frames(&mut bus), 0);
        assert_eq!(bus.truth().load(), 0.0, "at rest, holding gravity");
        assert_eq!(bus.node().stats().steps, 5);
        clock.sleep_until_ns(3_000_000).expect("sim");
        frames(&mut bus);
        assert_eq!(bus.node().stats().steps, 20);
    }

    #[test]
    fn the_node_records_and_traces_on_simulated_time() {
        let plant = PlantParams::default();
        let cfg = ProtocolConfig::new(plant.rated_current);
        let clock = SimulatedClock::new(0);
        let (frames_tx, mut frames_rx) = rtrb::RingBuffer::new(64);
        let (rows_tx, mut rows_rx) = rtrb::RingBuffer::new(64);
        let outputs = SimOutputs {
            frames: Some(frames_tx),
            trace: TraceSink::new(Some(rows_tx)),
        };
        let joint = SimJoint::new(&plant);
        let mut bus =
            SimBus::with_outputs(&joint, &cfg, 1e-3, clock.clone(), outputs).expect("joint");
        frames(&mut bus);
        clock.sleep_until_ns(2_050_000).expect("sim");
        frames(&mut bus);
        // Sensor ticks at 0, 1 and 2 ms, each a trace row and a recorded frame.
        let rows: Vec<_> = std::iter::from_fn(|| rows_rx.pop().ok()).collect();
        let at: Vec<_> = rows.iter().map(|r| r.at.as_micros()).collect();
        assert_eq!(at, [0, 1000, 2000]);
        assert!(frames_rx.pop().is_ok_and(|f| f.at.is_zero()));
        bus.close_outputs();
        assert_eq!(bus.trace_lost(), 0);
        assert_eq!(bus.node_link().bus().lost(), 0);
    }
}
