//! The `sim` backend: the simulated joint node of `ehs-plant`, in-process on a memory
//! bus, stepped in lock-step with the control thread right after each valve command
//! (like a CANopen node sampling on SYNC). The node's own dead time is one period
//! shorter than `[plant] dead_time_s`, because the controller reads each sensor frame
//! one period after the node sent it; the loop then sees exactly the configured dead
//! time, as in the offline simulation.

use std::time::Duration;

use ehs_can::{MemoryBus, MemoryBusEnd};
use ehs_link::JointNodeLink;
use ehs_model::PlantParams;
use ehs_plant::node::{JointNode, NodeError, NodeOptions, STEP};
use ehs_protocol::ProtocolConfig;

/// The simulated joint and its end of the memory bus.
pub struct SimJoint {
    node: JointNode,
    link: JointNodeLink<MemoryBusEnd>,
    steps_per_period: u32,
    true_angle_rad: f64,
}

impl SimJoint {
    /// The joint for `plant` at rest at `initial_angle_rad`, and the controller's end
    /// of its bus.
    pub fn new(
        plant: &PlantParams,
        cfg: &ProtocolConfig,
        period_s: f64,
        initial_angle_rad: f64,
    ) -> Result<(Self, MemoryBusEnd), NodeError> {
        let node_plant = PlantParams {
            dead_time_s: (plant.dead_time_s - period_s).max(0.0),
            ..plant.clone()
        };
        let node = JointNode::new(&node_plant, cfg, &NodeOptions::new(cfg, initial_angle_rad))?;
        let (controller_end, node_end) = MemoryBus::pair(512);
        let link = JointNodeLink::new(node_end, cfg)
            .map_err(|e| NodeError::Setting(format!("protocol: {e}")))?;
        let steps = (period_s / STEP.as_secs_f64()).round().max(1.0) as u32;
        Ok((
            Self {
                node,
                link,
                steps_per_period: steps,
                true_angle_rad: initial_angle_rad,
            },
            controller_end,
        ))
    }

    /// Runs the node for one control period starting at `now_s` (allocation-free).
    pub fn step_period(&mut self, now_s: f64) {
        let step_s = STEP.as_secs_f64();
        for i in 0..self.steps_per_period {
            let now = Duration::from_secs_f64((now_s + f64::from(i) * step_s).max(0.0));
            if let Some(truth) = self.node.step(&mut self.link, now) {
                self.true_angle_rad = truth.state.theta_rad;
            }
        }
    }

    /// The true (undelayed) joint angle at the last sensor tick, rad.
    pub fn true_angle_rad(&self) -> f64 {
        self.true_angle_rad
    }
}
