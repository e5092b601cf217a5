//! The `sim` backend's bus: the simulated joint node of `ehs-node` behind a bus, on the
//! control loop's simulated time.
//!
//! Before every access to the bus the node runs the steps (100 us each) due before the
//! current simulated time. It therefore sees each frame the controller sent at its first
//! step after the sending, and in the order sent (the period's valve command, then the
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

use std::time::Duration;

use ehs_can::{BusError, BusState, CanBus, Frame, MemoryBus, MemoryBusEnd};
use ehs_link::JointNodeLink;
use ehs_model::PlantParams;
use ehs_node::node::{JointNode, NodeError, NodeOptions};
use ehs_node::valve_fault::ValveFaults;
use ehs_protocol::ProtocolConfig;
use ehs_rt::{SharedF64, SimulatedClock};
use std::sync::Arc;

/// Frames in flight each way; far more than one period's traffic.
const RING_FRAMES: usize = 512;

/// The simulated joint: its plant, where it starts, and the valve faults injected.
#[derive(Clone, Debug, PartialEq)]
pub struct SimJoint {
    /// The joint's plant; its `dead_time_s` is the dead time the control loop sees.
    pub plant: PlantParams,
    /// Where the joint starts, at rest holding gravity, rad.
    pub initial_angle_rad: f64,
    /// Valve faults (reversed, stuck) at simulated times since the joint started.
    pub valve_faults: ValveFaults,
}

impl SimJoint {
    /// `plant` at rest at 0 rad, no valve fault.
    pub fn new(plant: &PlantParams) -> Self {
        Self {
            plant: plant.clone(),
            initial_angle_rad: 0.0,
            valve_faults: ValveFaults::default(),
        }
    }
}

/// The controller's end of a bus with the simulated joint node on the other end.
pub struct SimBus {
    node: JointNode,
    link: JointNodeLink<MemoryBusEnd>,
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
        let node_plant = PlantParams {
            dead_time_s: (joint.plant.dead_time_s - period_s).max(0.0),
            ..joint.plant.clone()
        };
        let options = NodeOptions {
            valve_faults: joint.valve_faults,
            ..NodeOptions::new(cfg, joint.initial_angle_rad)
        };
        let node = JointNode::new(&node_plant, cfg, &options)?;
        let (controller, node_end) = MemoryBus::pair(RING_FRAMES);
        let link = JointNodeLink::new(node_end, cfg)
            .map_err(|e| NodeError::Setting(format!("protocol: {e}")))?;
        let step_ns = u64::try_from(node.step_period().as_nanos())
            .map_err(|_| NodeError::Setting("node step out of range".into()))?;
        let truth = Arc::new(SharedF64::new(node.plant_state().theta_rad));
        Ok(Self {
            node,
            link,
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

    /// Runs the node's steps due before the current simulated time (allocation-free).
    fn run_node(&mut self) {
        let now_ns = self.clock.ns();
        let next_ns = self.next_step_ns.get_or_insert(now_ns);
        while *next_ns < now_ns {
            self.node
                .step(&mut self.link, Duration::from_nanos(*next_ns));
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
        assert_eq!(bus.node.stats().steps, 5);
        clock.sleep_until_ns(3_000_000).expect("sim");
        frames(&mut bus);
        assert_eq!(bus.node.stats().steps, 20);
    }
}
