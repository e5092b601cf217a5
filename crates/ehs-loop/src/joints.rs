//! Every joint of the exoskeleton in one period, with one stop for all: the one
//! orchestration of the control core's phases (a single [`Core`]'s `cycle` runs it on
//! itself alone).
//!
//! Each period: the operator's e-stop flag once for all; every joint's bus drained, its
//! inputs checked and its law run; every joint's fault latched and the stale-command
//! check made once for all; then the one stop: a fault on any joint stops every other
//! joint in the same period, in a controlled stop (category 1, `E501`) or, when the
//! faulted joint's stop is immediate (category 0, e-stops included), at once (`E502`);
//! then every joint's decision, and every joint's valve command back to back (the command
//! skew is the wall time from the first send to the last); last the heartbeats,
//! emergency frames and one record per joint. Operator commands act on the exoskeleton
//! as a whole: each is checked on every joint first and refused whole if one refuses,
//! so that no joint runs while another is latched.

use std::time::Duration;

use ehs_can::CanBus;
use ehs_protocol::ValveMode;
use ehs_safety::{Fault, FaultKind, StopCategory};

use crate::core::{Command, Core, CoreRefusal, Step, Timing, UpdateRefusal};
use crate::rt::Update;
use crate::telemetry::CycleRecord;

/// The most joints one loop runs (the protocol's node ids 1 to 4).
pub const MAX_JOINTS: usize = 4;

/// The control cores of every joint, in configuration order (1 to [`MAX_JOINTS`]).
pub struct Joints<B: CanBus> {
    cores: Vec<Core<B>>,
}

/// A loop was given no joint, or more than [`MAX_JOINTS`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JointCount(pub usize);

impl std::fmt::Display for JointCount {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} joints: a loop runs 1 to {MAX_JOINTS}", self.0)
    }
}

impl std::error::Error for JointCount {}

impl<B: CanBus> From<Core<B>> for Joints<B> {
    fn from(core: Core<B>) -> Self {
        Self { cores: vec![core] }
    }
}

impl<B: CanBus> Joints<B> {
    /// The joints of `cores`, in their order (the index is the record's `joint`).
    pub fn new(cores: Vec<Core<B>>) -> Result<Self, JointCount> {
        if (1..=MAX_JOINTS).contains(&cores.len()) {
            Ok(Self { cores })
        } else {
            Err(JointCount(cores.len()))
        }
    }

    /// The cores, in configuration order.
    pub fn cores(&self) -> &[Core<B>] {
        &self.cores
    }

    /// The cores, mutably (set-up and tests).
    pub fn cores_mut(&mut self) -> &mut [Core<B>] {
        &mut self.cores
    }

    /// The first joint's core (the only one of a single joint; a loop has at least one).
    pub fn first(&self) -> &Core<B> {
        &self.cores[0]
    }

    /// The first joint's core, mutably.
    pub fn first_mut(&mut self) -> &mut Core<B> {
        &mut self.cores[0]
    }

    /// The cores, to be freed by the caller.
    pub fn into_cores(self) -> Vec<Core<B>> {
        self.cores
    }

    /// Runs one period of every joint (the phases in the module's docs). `elapsed` is
    /// the control time since the period read the bus, asked once, just before an
    /// energising command would go out; `wall_ns` reads the wall clock, ns, at each send;
    /// `out` gets each joint's record in order. Returns the command skew, ns.
    pub fn cycle_checked(
        &mut self,
        timing: &Timing,
        elapsed: impl FnOnce() -> Duration,
        wall_ns: impl FnMut() -> u64,
        out: impl FnMut(CycleRecord),
    ) -> u64 {
        period(&mut self.cores, timing, elapsed, wall_ns, out)
    }

    /// Phase 8, the mid-period check at `now` (control time): an operator e-stop
    /// request, or an engaged e-stop frame on any joint's bus, stops every valve now
    /// instead of at the next period. Returns true if it stopped.
    pub fn estop_check(&mut self, now: Duration) -> bool {
        estop_check(&mut self.cores, now)
    }

    /// Applies an operator command at `now` to every joint, or to none: refused whole
    /// (with the first joint's refusal) if any joint would refuse it.
    pub fn command(&mut self, cmd: Command, now: Duration) -> Result<(), CoreRefusal> {
        for core in &self.cores {
            core.check_command(cmd, now)?;
        }
        for core in &mut self.cores {
            core.command(cmd, now)?;
        }
        Ok(())
    }

    /// Applies `update` (one [`JointUpdate`](crate::rt::JointUpdate) per joint, in
    /// order) whole, or refuses it whole (nothing changed on any joint). `update` gets
    /// back what it replaced, to be freed off the control thread.
    pub fn apply(&mut self, update: &mut Update) -> Result<(), UpdateRefusal> {
        if update.joints.len() != self.cores.len() {
            return Err(UpdateRefusal::JointCount {
                expected: self.cores.len(),
                got: update.joints.len(),
            });
        }
        for (core, joint) in self.cores.iter().zip(&update.joints) {
            core.check_update(joint)?;
        }
        for (core, joint) in self.cores.iter_mut().zip(&mut update.joints) {
            core.apply(joint)?;
        }
        Ok(())
    }
}

/// One period of `cores` (at most [`MAX_JOINTS`]; see [`Joints::cycle_checked`]).
pub(crate) fn period<B: CanBus>(
    cores: &mut [Core<B>],
    timing: &Timing,
    elapsed: impl FnOnce() -> Duration,
    mut wall_ns: impl FnMut() -> u64,
    mut out: impl FnMut(CycleRecord),
) -> u64 {
    let n = cores.len().min(MAX_JOINTS);
    let cores = &mut cores[..n];
    let mut steps = [Step::default(); MAX_JOINTS];
    let steps = &mut steps[..n];
    // 1. The operator's e-stop flag (commands and updates came before the period).
    if take_estop_request(cores) {
        for core in cores.iter_mut() {
            core.estop(FaultKind::EStopOperator);
        }
    }
    // 2. to 4. Every joint: drain its bus, check its inputs, run its law.
    for (core, step) in cores.iter_mut().zip(steps.iter_mut()) {
        *step = core.sense(timing);
    }
    // 5. Every joint's fault latched; a command that would go out stale is a fault
    // (the elapsed time read once, for all).
    let mut energise = false;
    for (core, step) in cores.iter_mut().zip(steps.iter_mut()) {
        energise |= core.latch(step);
    }
    if energise {
        let elapsed = elapsed();
        for (core, step) in cores.iter_mut().zip(steps.iter()) {
            core.check_stale(step, elapsed, timing);
        }
    }
    // The one stop, then what the safety machine of each lets its valve have.
    one_stop(cores);
    for (core, step) in cores.iter_mut().zip(steps.iter_mut()) {
        core.drive(step);
    }
    // 6. The valve commands back to back, then heartbeats and emergency frames.
    let first_ns = wall_ns();
    let mut last_ns = first_ns;
    for (i, (core, step)) in cores.iter_mut().zip(steps.iter()).enumerate() {
        if i > 0 {
            last_ns = wall_ns();
        }
        core.send_command(step);
    }
    for core in cores.iter_mut() {
        core.housekeeping(timing.now);
    }
    // 7. One record per joint.
    for (i, (core, step)) in cores.iter().zip(steps.iter()).enumerate() {
        out(CycleRecord {
            joint: u8::try_from(i).unwrap_or(u8::MAX),
            ..core.record(timing, step)
        });
    }
    last_ns.saturating_sub(first_ns)
}

/// The mid-period e-stop check of `cores` (see [`Joints::estop_check`]).
pub(crate) fn estop_check<B: CanBus>(cores: &mut [Core<B>], now: Duration) -> bool {
    let requested = take_estop_request(cores);
    let mut bus = false;
    for core in cores.iter_mut() {
        bus |= core.take_estop_frame(now);
    }
    if !requested && !bus {
        return false;
    }
    let kind = if requested {
        FaultKind::EStopOperator
    } else {
        FaultKind::EStopBus
    };
    for core in cores.iter_mut() {
        let already = core.latched();
        core.estop(kind);
        if !already {
            core.send(0.0, ValveMode::Disabled);
        }
    }
    true
}

/// Takes every core's e-stop flag (the daemon's cores share one): whether any was set.
fn take_estop_request<B: CanBus>(cores: &[Core<B>]) -> bool {
    cores
        .iter()
        .fold(false, |any, core| core.take_estop_request() | any)
}

/// The one stop: while any joint stops for a fault of its own, every joint that does
/// not gets another joint's stop, as strict as the strictest such fault's category and
/// never weaker than category 1. A joint stopping for its own fault keeps its own stop.
fn one_stop<B: CanBus>(cores: &mut [Core<B>]) {
    let mut source: Option<(usize, StopCategory)> = None;
    for (i, core) in cores.iter().enumerate() {
        let Some(fault) = core.stop_cause().filter(|f| !f.kind.is_other_joint()) else {
            continue;
        };
        let category = fault.kind.category();
        if source.is_none_or(|(_, c)| c == StopCategory::Cat1 && category == StopCategory::Cat0) {
            source = Some((i, category));
        }
    }
    let Some((faulted, category)) = source else {
        return;
    };
    #[allow(clippy::cast_precision_loss)] // an index of at most MAX_JOINTS
    let stop = Fault::new(FaultKind::other_joint(category), faulted as f64);
    for (i, core) in cores.iter_mut().enumerate() {
        let own = core.stop_cause().is_some_and(|f| !f.kind.is_other_joint());
        if i != faulted && !own {
            core.impose(stop);
        }
    }
}

#[cfg(test)]
mod tests;
