//! The node's loops: alone on a bus, or with the stand-in controller on the
//! in-memory bus, in real time or simulated time.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ehs_can::CanBus;
use ehs_link::{ControllerLink, JointNodeLink};
use nix::errno::Errno;
use rtrb::Producer;

use crate::clock::Ticker;
use crate::controller::LoopController;
use crate::node::{JointNode, Truth};
use crate::record::RecordingBus;

/// Errors are taken from this trajectory time on, s (as in ehs-sim: the
/// start-up transient is excluded).
pub const SETTLE_S: f64 = 1.0;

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

/// When a loop ends: after `steps` ticks (if given) or when `stop` is set.
#[derive(Clone, Copy, Debug)]
pub struct Until<'a> {
    /// Ticks (node steps) to run; `None`: until stopped.
    pub steps: Option<u64>,
    /// Set by a signal handler thread.
    pub stop: &'a AtomicBool,
}

impl Until<'_> {
    fn reached(&self, ticks: u64) -> bool {
        self.steps.is_some_and(|n| ticks >= n) || self.stop.load(Ordering::Acquire)
    }
}

/// Runs the node on its bus, one node step per tick of `ticker` (whose
/// period must be the node's step).
pub fn run_node<B: CanBus>(
    node: &mut JointNode,
    link: &mut JointNodeLink<RecordingBus<B>>,
    ticker: &mut Ticker,
    until: Until<'_>,
    trace: &mut TraceSink,
) -> Result<(), Errno> {
    while !until.reached(ticker.ticks()) {
        let now = ticker.tick()?;
        link.bus_mut().set_now(now);
        if let Some(truth) = node.step(link, now) {
            trace.push(TraceRow { at: now, truth });
        }
    }
    Ok(())
}

/// Tracking error of the true plant angle against the reference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tracking {
    /// Samples taken (one per control period from [`SETTLE_S`] on).
    pub samples: u64,
    sum_sq_rad2: f64,
    peak_rad: f64,
}

impl Tracking {
    /// Adds one error sample, rad.
    pub fn add(&mut self, error_rad: f64) {
        self.samples += 1;
        self.sum_sq_rad2 += error_rad * error_rad;
        self.peak_rad = self.peak_rad.max(error_rad.abs());
    }

    /// RMS error, deg (`None` without samples).
    pub fn rms_deg(&self) -> Option<f64> {
        (self.samples > 0).then(|| (self.sum_sq_rad2 / self.samples as f64).sqrt().to_degrees())
    }

    /// Peak |error|, deg (`None` without samples).
    pub fn peak_deg(&self) -> Option<f64> {
        (self.samples > 0).then(|| self.peak_rad.to_degrees())
    }
}

/// The node and the stand-in controller on one bus, in one thread: the node
/// steps every tick, the controller runs every `control_every` ticks right
/// after it. Both run on the ticks' nominal time: real time only paces the
/// loop, so a stall of this thread delays both alike instead of looking
/// like a silent controller to the node. Returns the tracking error of the
/// true angle.
#[allow(clippy::too_many_arguments)]
pub fn run_closed_loop<N: CanBus, C: CanBus>(
    node: &mut JointNode,
    node_link: &mut JointNodeLink<RecordingBus<N>>,
    controller: &mut LoopController,
    controller_link: &mut ControllerLink<C>,
    control_every: u64,
    ticker: &mut Ticker,
    until: Until<'_>,
    trace: &mut TraceSink,
) -> Result<Tracking, Errno> {
    let mut tracking = Tracking::default();
    while !until.reached(ticker.ticks()) {
        let k = ticker.ticks();
        let (now, _) = ticker.tick_nominal()?;
        let theta_rad = node.plant_state().theta_rad;
        node_link.bus_mut().set_now(now);
        if let Some(truth) = node.step(node_link, now) {
            trace.push(TraceRow { at: now, truth });
        }
        if k % control_every.max(1) == 0 {
            let cycle = controller.cycle(controller_link, now);
            if cycle.t_s.is_some_and(|t| t >= SETTLE_S) {
                tracking.add(theta_rad - cycle.ref_rad);
            }
        }
    }
    Ok(tracking)
}

/// Node steps per control period; `None` unless `period_s` is a positive
/// whole number of `step`s.
pub fn steps_per_period(period_s: f64, step: Duration) -> Option<u64> {
    let steps = period_s / step.as_secs_f64();
    let rounded = steps.round();
    (period_s.is_finite() && rounded >= 1.0 && (steps - rounded).abs() < 1e-6)
        .then_some(rounded as u64)
}

/// Steps of length `step` in `d` (rounded down).
pub fn steps_in(d: Duration, step: Duration) -> u64 {
    (d.as_nanos() / step.as_nanos().max(1)) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_reports_rms_and_peak_in_degrees() {
        let mut t = Tracking::default();
        assert_eq!(t.rms_deg(), None);
        for e in [0.01, -0.01, 0.01, -0.01] {
            t.add(e);
        }
        assert!((t.rms_deg().expect("samples") - 0.01f64.to_degrees()).abs() < 1e-12);
        t.add(-0.03);
        assert!((t.peak_deg().expect("samples") - 0.03f64.to_degrees()).abs() < 1e-12);
        assert_eq!(t.samples, 5);
    }

    #[test]
    fn control_periods_must_be_whole_steps() {
        let step = Duration::from_micros(100);
        assert_eq!(steps_per_period(1e-3, step), Some(10));
        assert_eq!(steps_per_period(2e-4, step), Some(2));
        assert_eq!(steps_per_period(1e-3, step * 10), Some(1));
        assert_eq!(steps_per_period(1.5e-4, step), None);
        assert_eq!(steps_per_period(0.0, step), None);
        assert_eq!(steps_per_period(f64::NAN, step), None);
        assert_eq!(steps_in(Duration::from_millis(5), step), 50);
    }
}
