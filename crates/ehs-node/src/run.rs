//! The nodes' own step loop on their buses (`ehs-node --iface`, one or several node ids
//! in one loop, [`run_nodes`]), and what every loop that steps a node shares: one step
//! with its record and trace ([`step_traced`]).
//!
//! The loop runs on `ehs_rt::PeriodicTimer`, one node step per deadline. After a late
//! wake-up the timer has skipped the deadlines that passed: the node integrates the
//! plant over the missed steps ([`JointNode::coast`]) and then runs the current step,
//! which sends at most one frame per stream. Catching up is right for the physics (the
//! joint moved on while the process slept), wrong for the bus: no burst of frames.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ehs_can::CanBus;
use ehs_link::JointNodeLink;
use ehs_rt::{Clock, CycleCounters, CycleStats, PeriodicTimer};
use nix::errno::Errno;
use rtrb::Producer;

use crate::node::{JointNode, Truth};
use crate::record::RecordingBus;

/// A true-plant sample for a trace: the monotonic time of its step and the
/// plant then.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceRow {
    /// Monotonic time of the step (simulated time in a simulated run).
    pub at: Duration,
    /// The plant and node at that step.
    pub truth: Truth,
}

/// Where the loop sends its trace rows, and how many did not fit.
#[derive(Debug, Default)]
pub struct TraceSink {
    producer: Option<Producer<TraceRow>>,
    lost: u64,
}

impl TraceSink {
    /// A sink into `producer` (`None`: no trace).
    pub fn new(producer: Option<Producer<TraceRow>>) -> Self {
        Self { producer, lost: 0 }
    }

    /// Rows not traced because the ring was full.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Drops the producer so that the writer finishes.
    pub fn close(&mut self) {
        self.producer = None;
    }

    fn push(&mut self, row: TraceRow) {
        if let Some(p) = &mut self.producer
            && p.push(row).is_err()
        {
            self.lost += 1;
        }
    }
}

/// When a loop ends: after `steps` node steps (if given) or when `stop` is set.
#[derive(Clone, Copy, Debug)]
pub struct Until<'a> {
    /// Node steps to run (missed ones included); `None`: until stopped.
    pub steps: Option<u64>,
    /// Set by a signal handler thread.
    pub stop: &'a AtomicBool,
}

impl Until<'_> {
    fn reached(&self, steps: u64) -> bool {
        self.steps.is_some_and(|n| steps >= n) || self.stop.load(Ordering::Acquire)
    }
}

/// One node step at monotonic time `now`: the recording stamped with it, a trace row at
/// a sensor tick. Allocation-free.
pub fn step_traced<B: CanBus>(
    node: &mut JointNode,
    link: &mut JointNodeLink<RecordingBus<B>>,
    now: Duration,
    trace: &mut TraceSink,
) {
    link.bus_mut().set_now(now);
    if let Some(truth) = node.step(link, now) {
        trace.push(TraceRow { at: now, truth });
    }
}

/// One node of a loop: the node, its link on its own bus, and its trace.
pub struct Served<B: CanBus> {
    /// The node (plant, deadman, faults).
    pub node: JointNode,
    /// Its link, on its own bus (opened with its node id's receive IDs).
    pub link: JointNodeLink<RecordingBus<B>>,
    /// Where its trace rows go.
    pub trace: TraceSink,
}

/// Runs every node of `nodes` on its bus, all on one step per deadline of `timer`
/// (whose period must be the nodes' step), until `until` counts that many steps; after a
/// late wake-up the missed steps are coasted over by every node. A step's time is the
/// clock's reading at its wake-up, the same for every node: each node's deadman and the
/// controller's heartbeat run on the node's own clock. One node is a slice of one.
/// Returns the timer's counters (missed deadlines are the steps coasted over).
/// Allocation-free.
pub fn run_nodes<B: CanBus, C: Clock>(
    nodes: &mut [Served<B>],
    timer: &mut PeriodicTimer<C>,
    until: Until<'_>,
) -> Result<CycleCounters, Errno> {
    let mut stats = CycleStats::new(u32::MAX);
    let mut steps = 0u64;
    while !until.reached(steps) {
        let wake = timer.wait()?;
        stats.record(&wake);
        let now = Duration::from_nanos(wake.woke_ns);
        for served in nodes.iter_mut() {
            served.node.coast(u64::from(wake.missed_periods));
            step_traced(&mut served.node, &mut served.link, now, &mut served.trace);
        }
        steps += 1 + u64::from(wake.missed_periods);
    }
    Ok(stats.counters())
}

/// Steps of length `step` in `d` (rounded down).
pub fn steps_in(d: Duration, step: Duration) -> u64 {
    (d.as_nanos() / step.as_nanos().max(1)) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_count_whole_steps() {
        let step = Duration::from_micros(100);
        assert_eq!(steps_in(Duration::from_millis(5), step), 50);
        assert_eq!(steps_in(Duration::from_micros(250), step), 2);
    }
}
