//! The real-time control thread: SCHED_FIFO, locked memory, an absolute 1 kHz schedule,
//! the control core each period and an e-stop check at mid-period. Everything it needs
//! is allocated before the loop; after that it allocates nothing, takes no lock, logs
//! nothing and makes no blocking call: operator commands, updates and telemetry cross
//! wait-free rings, shared status crosses atomics.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU16, AtomicU64, Ordering};

use ehs_can::CanBus;
use ehs_control::ControllerParams;
use ehs_rt::{
    Clock, CycleCounters, CycleSample, CycleStats, MonotonicClock, PeriodicTimer, RtConfig,
    SampleSink,
};
use ehs_safety::{Limits, SafetyParams};
use rtrb::{Consumer, Producer};

use crate::core::{Command, Core, CoreRefusal, SharedTrajectory, Timing};
use crate::sim::SimJoint;
use crate::telemetry::CycleRecord;

/// Data handed to the control thread; it comes back through the retired ring so that it
/// is freed off the control thread.
pub enum Update {
    /// New gains and predictor filter, applied at the next period.
    Retune(Box<ControllerParams>),
    /// A new trajectory for the next start (the old one comes back in its place).
    Trajectory(SharedTrajectory),
    /// New `[limits]` and `[safety]`, applied only while the joint is not active (the
    /// old ones come back in their place, or the new ones unapplied).
    Safety(Box<SafetyUpdate>),
}

/// Trip limits and monitoring bounds for [`Update::Safety`].
#[derive(Debug)]
pub struct SafetyUpdate {
    /// Trip limits, soft band, current limiter.
    pub limits: Limits,
    /// Monitoring bounds.
    pub safety: SafetyParams,
    /// Set by the control thread: whether they were applied.
    pub applied: bool,
}

/// The answer to one operator command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reply {
    /// The command.
    pub command: Command,
    /// Accepted, or why not.
    pub result: Result<(), CoreRefusal>,
    /// Sequence number the supervisor gave the command.
    pub seq: u64,
}

/// Status shared with the supervisor through atomics.
#[derive(Debug, Default)]
pub struct Shared {
    /// Incremented every period: the supervisor pings the watchdog only while it moves.
    pub heartbeat: AtomicU64,
    /// Set by the supervisor: leave the loop at the next period.
    pub stop: AtomicBool,
    /// Set by the supervisor or the socket thread: e-stop now (checked twice a period).
    pub estop: Arc<AtomicBool>,
    /// `StateCode` of the last period.
    pub state: AtomicU8,
    /// Latched fault code of the last period.
    pub fault_code: AtomicU16,
    /// Telemetry records dropped because the ring was full.
    pub telemetry_dropped: AtomicU64,
}

/// The control thread's ends of the rings.
pub struct Channels {
    /// Operator commands with their sequence numbers.
    pub commands: Consumer<(u64, Command)>,
    /// Replies.
    pub replies: Producer<Reply>,
    /// Updates in.
    pub updates: Consumer<Update>,
    /// Updates (or what they replaced) out, to be freed by the supervisor.
    pub retired: Producer<Update>,
    /// One record per period.
    pub telemetry: Producer<CycleRecord>,
    /// One latency sample per period (histograms off the thread).
    pub samples: SampleSink,
}

/// How the loop ended, and everything it owned: handed back so that the caller frees
/// it, not the control thread (whose stack ends with the loop).
pub struct Exit<B: CanBus> {
    /// Deadline counters.
    pub counters: CycleCounters,
    /// The control core.
    pub core: Core<B>,
    /// The simulated joint, if any.
    pub sim: Option<SimJoint>,
    /// The loop's ends of the rings.
    pub channels: Channels,
    /// An update (or what it replaced) the retired ring had no room for.
    pub unretired: Option<Update>,
}

/// Runs the loop until `shared.stop` is set. Call on the thread already prepared with
/// `ehs_rt::apply_current_thread`.
pub fn run<B: CanBus>(
    mut core: Core<B>,
    mut sim: Option<SimJoint>,
    rt: &RtConfig,
    mut ch: Channels,
    shared: &Shared,
) -> Result<Exit<B>, nix::errno::Errno> {
    let period_ns = rt.period_ns();
    let clock = MonotonicClock;
    let t0_ns = clock.now_ns()?;
    let mut timer = PeriodicTimer::start(period_ns)?;
    let mut stats = CycleStats::new(rt.max_consecutive_overruns);
    let mut retire_later: Option<Update> = None;
    let mut exec_ns = 0u64;
    let seconds = |ns: u64| ns.saturating_sub(t0_ns) as f64 * 1e-9;
    // The simulated joint runs in lock-step on simulated time: one period per cycle.
    // A stall of this thread pauses plant, reference and monitors together (the
    // deadline monitor still counts it, on the wall clock).
    let period_s = rt.period_s;
    let lock_step = sim.is_some();
    let mut sim_cycles = 0u64;
    while !shared.stop.load(Ordering::Acquire) {
        let wake = timer.wait()?;
        stats.record(&wake);
        let now_s = if lock_step {
            sim_cycles += 1;
            sim_cycles as f64 * period_s
        } else {
            seconds(wake.woke_ns)
        };

        while let Ok((seq, command)) = ch.commands.pop() {
            let result = core.command(command, now_s);
            let _ = ch.replies.push(Reply {
                command,
                result,
                seq,
            });
        }
        if let Some(old) = retire_later.take() {
            retire_later = ch.retired.push(old).err().map(|rtrb::PushError::Full(u)| u);
        }
        if retire_later.is_none()
            && let Ok(update) = ch.updates.pop()
        {
            let old = match update {
                Update::Retune(params) => {
                    core.retune(&params);
                    Update::Retune(params)
                }
                Update::Trajectory(t) => match core.set_trajectory(t) {
                    Ok(previous) | Err(previous) => Update::Trajectory(previous),
                },
                Update::Safety(mut u) => {
                    u.applied = core.set_safety(&mut u.limits, &mut u.safety);
                    Update::Safety(u)
                }
            };
            retire_later = ch.retired.push(old).err().map(|rtrb::PushError::Full(u)| u);
        }

        // A command computed from data older than the sensor timeout is stale (the
        // thread was preempted, or the process stopped, after this period read the
        // bus): it is never sent. (The lock-step simulated joint waits for it.)
        let woke_ns = wake.woke_ns;
        let timing = Timing {
            now_s,
            latency_s: wake.latency_ns as f64 * 1e-9,
            exec_s: exec_ns as f64 * 1e-9,
            consecutive_overruns: stats.counters().consecutive_missed,
        };
        let mut record = core.cycle_checked(timing, || match clock.now_ns() {
            _ if lock_step => 0.0,
            Ok(t) => t.saturating_sub(woke_ns) as f64 * 1e-9,
            Err(_) => f64::INFINITY,
        });
        if let Some(joint) = sim.as_mut() {
            // The node's sensor tick at the start of its period is the plant at now_s.
            joint.step_period(now_s);
            record.theta_true_rad = joint.true_angle_rad();
        }
        shared.state.store(record.state as u8, Ordering::Release);
        shared
            .fault_code
            .store(record.fault_code, Ordering::Release);
        if ch.telemetry.push(record).is_err() {
            shared.telemetry_dropped.fetch_add(1, Ordering::Relaxed);
        }
        exec_ns = clock.now_ns()?.saturating_sub(wake.woke_ns);
        ch.samples.push(CycleSample {
            cycle: record.cycle,
            latency_ns: u32::try_from(wake.latency_ns).unwrap_or(u32::MAX),
            exec_ns: u32::try_from(exec_ns).unwrap_or(u32::MAX),
            missed_periods: wake.missed_periods,
        });
        shared.heartbeat.fetch_add(1, Ordering::Release);

        // Half a period later: act on an e-stop without waiting for the next period.
        clock.sleep_until_ns(wake.deadline_ns + period_ns / 2)?;
        let check_s = if lock_step {
            now_s + 0.5 * period_s
        } else {
            seconds(clock.now_ns()?)
        };
        core.estop_check(check_s);
    }
    Ok(Exit {
        counters: stats.counters(),
        core,
        sim,
        channels: ch,
        unretired: retire_later,
    })
}
