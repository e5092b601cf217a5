//! The real-time control thread: SCHED_FIFO, locked memory, an absolute 1 kHz schedule,
//! the control core each period and an e-stop check at mid-period. Everything it needs
//! is allocated before the loop; after that it allocates nothing, takes no lock, logs
//! nothing and makes no blocking call: operator commands, updates and telemetry cross
//! wait-free rings, shared status crosses atomics.
//!
//! The loop does not know which backend it drives: the bus ([`CanBus`]) and the
//! clocks ([`Clocks`]) are injected, so the code is the same for SocketCAN, for the
//! simulated joint and for tests that drive it on simulated time.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU16, AtomicU64, Ordering};
use std::time::Duration;

use ehs_control::ControllerParams;
use ehs_rt::{
    ChannelError, Clock, CycleCounters, CycleSample, CycleStats, PeriodicTimer, RtConfig,
    SampleRecorder, SampleSink, sample_channel,
};
use ehs_safety::{Limits, SafetyParams};
use rtrb::{Consumer, Producer, RingBuffer};

use nix::errno::Errno;

use crate::core::{Command, CoreRefusal, SharedTrajectory, Timing, UpdateRefusal};
use crate::joints::Joints;
use crate::telemetry::CycleRecord;
use ehs_can::CanBus;

/// Fault injection for the supervisor's tests (compiled only with the `stall-injection`
/// feature, which only the daemon's test builds enable, never into the daemon): while
/// set, the control thread stalls at the top of each period, as a thread that is
/// starved or hung would.
#[cfg(feature = "stall-injection")]
pub static STALL: AtomicBool = AtomicBool::new(false);

/// New settings for the control thread, applied whole at the start of a period or not at
/// all, on every joint or on none (a reload is all or nothing). It comes back through the
/// retired ring holding what it replaced, so that the old settings are freed off the
/// control thread.
#[derive(Default)]
pub struct Update {
    /// The sender's number for it, echoed with the outcome.
    pub seq: u64,
    /// Each joint's new settings, in configuration order (one per joint the loop runs).
    pub joints: Vec<JointUpdate>,
    /// Set by the control thread: applied, or refused (nothing of it applied).
    pub outcome: Option<Result<(), UpdateRefusal>>,
}

/// One joint's part of an [`Update`].
#[derive(Default)]
pub struct JointUpdate {
    /// New `[limits]` and `[safety]`: only while the joint is not active.
    pub safety: Option<SafetySettings>,
    /// New gains and predictor filter.
    pub controller: Option<ControllerParams>,
    /// A new trajectory for the next start with its blend time from the measured angle
    /// (`[reference] blend_s`), s: only while the joint does not move under control.
    pub trajectory: Option<(SharedTrajectory, f64)>,
}

/// Trip limits and monitoring bounds for [`JointUpdate::safety`].
#[derive(Debug)]
pub struct SafetySettings {
    /// Trip limits, soft band, current limiter.
    pub limits: Limits,
    /// Monitoring bounds.
    pub safety: SafetyParams,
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
    /// `StateCode` of the last period: the most severe joint's
    /// ([`StateCode::severity`]).
    pub state: AtomicU8,
    /// Latched fault code of the last period: that joint's.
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
    pub updates: Consumer<Box<Update>>,
    /// Updates (holding what they replaced) out, to be freed by the supervisor.
    pub retired: Producer<Box<Update>>,
    /// One record per joint per period.
    pub telemetry: Producer<CycleRecord>,
    /// One latency sample per period (histograms off the thread).
    pub samples: SampleSink,
}

/// The other ends of the rings: the supervisor's (or a test's).
pub struct Ends {
    /// Operator commands with their sequence numbers.
    pub commands: Producer<(u64, Command)>,
    /// Replies.
    pub replies: Consumer<Reply>,
    /// Updates for the control thread.
    pub updates: Producer<Box<Update>>,
    /// What the control thread hands back, to be freed here.
    pub retired: Consumer<Box<Update>>,
    /// One record per joint per period.
    pub telemetry: Consumer<CycleRecord>,
    /// The latency samples, into histograms.
    pub samples: SampleRecorder,
}

/// The rings between the control thread and the supervisor, both ends: room for
/// `commands` operator commands (and as many replies), `updates` updates (and as many
/// retired), `telemetry` records (and as many latency samples).
pub fn rings(
    commands: usize,
    updates: usize,
    telemetry: usize,
) -> Result<(Channels, Ends), ChannelError> {
    let (commands_tx, commands_rx) = RingBuffer::new(commands);
    let (replies_tx, replies_rx) = RingBuffer::new(commands);
    let (updates_tx, updates_rx) = RingBuffer::new(updates);
    let (retired_tx, retired_rx) = RingBuffer::new(updates);
    let (telemetry_tx, telemetry_rx) = RingBuffer::new(telemetry);
    let (sink, samples) = sample_channel(telemetry)?;
    let channels = Channels {
        commands: commands_rx,
        replies: replies_tx,
        updates: updates_rx,
        retired: retired_tx,
        telemetry: telemetry_tx,
        samples: sink,
    };
    let ends = Ends {
        commands: commands_tx,
        replies: replies_rx,
        updates: updates_tx,
        retired: retired_rx,
        telemetry: telemetry_rx,
        samples,
    };
    Ok((channels, ends))
}

/// The control thread's two clocks.
///
/// The loop sleeps on `wall` to each period's deadline and to its middle, and measures
/// its deadlines on it (wake-up latency, execution time, overruns). It then brings
/// `control` to the same instant of its own schedule, `start + k * period` (and half a
/// period more), and reads the time the control acts on from it: period starts, sensor
/// and heartbeat ages, the stale-command check, the mid-period check. A control clock
/// that runs by itself (the monotonic clock) has already passed that instant, so it
/// only reads; simulated time moves there, exactly one period per cycle, whatever the
/// wall clock did. With both the same simulated clock a test drives the whole loop
/// deterministically.
#[derive(Clone, Debug)]
pub struct Clocks<W, C> {
    /// Paces the loop and measures its deadlines: the monotonic clock in the daemon.
    pub wall: W,
    /// The time the control acts on: the monotonic clock on a real bus, the simulated
    /// joint's simulated time for the sim backend (a stall of the machine then pauses
    /// plant and controller together, and the deadline monitor still counts it).
    pub control: C,
}

/// How the loop ended, and everything it owned: handed back so that the caller frees
/// it, not the control thread (whose stack ends with the loop).
pub struct Exit<B: CanBus> {
    /// Deadline counters.
    pub counters: CycleCounters,
    /// The joints' control cores, with their buses.
    pub joints: Joints<B>,
    /// The loop's ends of the rings.
    pub channels: Channels,
    /// An update (holding what it replaced) the retired ring had no room for.
    pub unretired: Option<Box<Update>>,
}

/// Runs the loop over `joints` (built before: `Joints::from(core)` for one) until
/// `shared.stop` is set. Call on the thread already prepared with
/// `ehs_rt::apply_current_thread`.
pub fn run<B: CanBus, W: Clock, C: Clock>(
    mut joints: Joints<B>,
    clocks: Clocks<W, C>,
    rt: &RtConfig,
    mut ch: Channels,
    shared: &Shared,
) -> Result<Exit<B>, Errno> {
    let period_ns = rt.period_ns();
    let Clocks { wall, control } = clocks;
    // Read before the wall schedule starts: a control clock that is the wall clock has
    // passed each scheduled instant by the time the loop asks for it.
    let t0_ns = control.now_ns()?;
    let mut timer = PeriodicTimer::with_clock(wall, period_ns)?;
    let mut stats = CycleStats::new(rt.max_consecutive_overruns);
    let mut retire_later: Option<Box<Update>> = None;
    let mut exec_ns = 0u64;
    let mut scheduled_ns = t0_ns;
    // The control path's time (crate::core): since the first reading, exactly.
    let since_start = |ns: u64| Duration::from_nanos(ns.saturating_sub(t0_ns));
    while !shared.stop.load(Ordering::Acquire) {
        #[cfg(feature = "stall-injection")]
        while STALL.load(Ordering::Acquire) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let wake = timer.wait()?;
        stats.record(&wake);
        scheduled_ns += period_ns;
        control.sleep_until_ns(scheduled_ns)?;
        let start_ns = control.now_ns()?;
        let now = since_start(start_ns);
        take_commands(&mut joints, &mut ch, now);
        retire_later = take_update(&mut joints, &mut ch, retire_later);

        // A command computed from data older than the sensor timeout is stale (the
        // thread was preempted, or the process stopped, after this period read the
        // bus): it is never sent. Measured on the control clock (simulated time does
        // not move within a period: the simulated joint waits for the command).
        let timing = Timing {
            now,
            latency: Duration::from_nanos(wake.latency_ns),
            exec: Duration::from_nanos(exec_ns),
            consecutive_overruns: stats.counters().consecutive_missed,
            overruns: stats.counters().overruns,
        };
        let elapsed = || match control.now_ns() {
            Ok(t) => Duration::from_nanos(t.saturating_sub(start_ns)),
            Err(_) => Duration::MAX,
        };
        let wall_ns = || timer.clock().now_ns().unwrap_or(0);
        let mut worst: Option<CycleRecord> = None;
        let skew_ns = joints.cycle_checked(&timing, elapsed, wall_ns, |record| {
            if ch.telemetry.push(record).is_err() {
                shared.telemetry_dropped.fetch_add(1, Ordering::Relaxed);
            }
            if worst.is_none_or(|w| record.state.severity() > w.state.severity()) {
                worst = Some(record);
            }
        });
        if let Some(record) = worst {
            shared.state.store(record.state.code(), Ordering::Release);
            shared
                .fault_code
                .store(record.fault_code, Ordering::Release);
        }
        exec_ns = timer.since_wake_ns()?;
        ch.samples.push(CycleSample {
            cycle: worst.map_or(0, |r| r.cycle),
            latency_ns: u32::try_from(wake.latency_ns).unwrap_or(u32::MAX),
            exec_ns: u32::try_from(exec_ns).unwrap_or(u32::MAX),
            missed_periods: wake.missed_periods,
            command_skew_ns: u32::try_from(skew_ns).unwrap_or(u32::MAX),
        });
        shared.heartbeat.fetch_add(1, Ordering::Release);

        // Half a period later: act on an e-stop without waiting for the next period.
        timer
            .clock()
            .sleep_until_ns(wake.deadline_ns + period_ns / 2)?;
        control.sleep_until_ns(scheduled_ns + period_ns / 2)?;
        joints.estop_check(since_start(control.now_ns()?));
    }
    Ok(Exit {
        counters: stats.counters(),
        joints,
        channels: ch,
        unretired: retire_later,
    })
}

/// Applies the pending operator commands (to every joint) and replies to each.
fn take_commands<B: CanBus>(joints: &mut Joints<B>, ch: &mut Channels, now: Duration) {
    while let Ok((seq, command)) = ch.commands.pop() {
        let result = joints.command(command, now);
        let _ = ch.replies.push(Reply {
            command,
            result,
            seq,
        });
    }
}

/// Retires what waits to be retired; then, if nothing waits any more (the retired ring
/// may be full), applies at most one update (whole or not at all) and retires it with
/// what it replaced and its outcome. Returns what still waits.
fn take_update<B: CanBus>(
    joints: &mut Joints<B>,
    ch: &mut Channels,
    waiting: Option<Box<Update>>,
) -> Option<Box<Update>> {
    let retire = |ch: &mut Channels, old: Box<Update>| {
        ch.retired.push(old).err().map(|rtrb::PushError::Full(u)| u)
    };
    let waiting = waiting.and_then(|old| retire(ch, old));
    if waiting.is_some() {
        return waiting;
    }
    let mut update = ch.updates.pop().ok()?;
    update.outcome = Some(joints.apply(&mut update));
    retire(ch, update)
}
