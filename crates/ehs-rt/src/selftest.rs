//! `ehsd selftest`: the real-time loop without I/O, measured like cyclictest.

use std::fmt;
use std::thread;
use std::time::Duration;

use nix::errno::Errno;
use serde::Serialize;

use crate::apply::apply_current_thread;
use crate::config::{Invalid, RtConfig};
use crate::report::{Gate, StartupReport};
use crate::stats::{
    ChannelError, CycleCounters, CycleSample, CycleStats, Percentiles, sample_channel,
};
use crate::timer::PeriodicTimer;

/// Samples the ring holds: 16 s at 1 kHz, far more than one drain interval.
const RING_CAPACITY: usize = 1 << 14;
/// How often the non-RT side drains the ring.
const DRAIN_INTERVAL: Duration = Duration::from_millis(20);
/// Stack of the selftest thread beyond the pre-faulted bytes.
const STACK_MARGIN_BYTES: usize = 256 << 10;

/// The version of the selftest's JSON document (`schema_version`).
pub const SELFTEST_SCHEMA_VERSION: u32 = 2;

/// What a selftest measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SelftestResult {
    /// [`SELFTEST_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The start-up report of the selftest thread.
    pub report: StartupReport,
    /// Its gate.
    pub gate: Gate,
    /// The period, ns.
    pub period_ns: u64,
    /// Deadline counters of the loop.
    pub cycles: CycleCounters,
    /// Timing samples recorded (one per cycle, less those dropped).
    pub samples: u64,
    /// Wake-up latency (actual wake-up minus deadline), µs.
    pub wakeup_latency_us: Percentiles,
    /// Execution time of each cycle (here only the loop's own bookkeeping), µs.
    pub exec_time_us: Percentiles,
    /// Samples the RT side dropped because the ring was full.
    pub dropped_samples: u64,
    /// Sleeps a signal interrupted (each resumed to its deadline).
    pub signal_interruptions: u64,
}

/// Why a selftest could not run.
#[derive(Debug, thiserror::Error)]
pub enum SelftestError {
    /// The `[realtime]` configuration is invalid.
    #[error("invalid [realtime] configuration: {0}")]
    Config(#[from] Invalid),
    /// The duration is shorter than one period.
    #[error("selftest duration {duration_s} s is shorter than one period")]
    Duration {
        /// The requested duration, s.
        duration_s: f64,
    },
    /// The sample ring could not be created.
    #[error(transparent)]
    Channel(#[from] ChannelError),
    /// The selftest thread could not be started.
    #[error("cannot start the selftest thread: {0}")]
    Spawn(#[source] std::io::Error),
    /// The clock or the sleep failed.
    #[error("periodic timer failed: {0}")]
    Timer(#[from] Errno),
    /// The selftest thread panicked.
    #[error("the selftest thread panicked")]
    Panicked,
}

/// Runs the control loop without I/O for `duration` on a new thread set up with
/// [`apply_current_thread`] (so like cyclictest: SCHED_FIFO at `cfg.priority`, absolute
/// sleeps at `cfg.period_s`), and returns its report and timing.
///
/// The loop runs even if the gate fails, so that the numbers show what the failure
/// costs. `mlockall` and `mallopt` apply to the whole calling process.
pub fn selftest(cfg: &RtConfig, duration: Duration) -> Result<SelftestResult, SelftestError> {
    cfg.validate()?;
    let period_ns = cfg.period_ns();
    let cycles = u64::try_from(duration.as_nanos() / u128::from(period_ns)).unwrap_or(u64::MAX);
    if cycles == 0 {
        return Err(SelftestError::Duration {
            duration_s: duration.as_secs_f64(),
        });
    }
    let (mut sink, mut recorder) = sample_channel(RING_CAPACITY)?;
    let thread_cfg = cfg.clone();
    let rt_thread = thread::Builder::new()
        .name("ehs-rt-selftest".to_owned())
        .stack_size(cfg.prefault_stack_bytes + STACK_MARGIN_BYTES)
        .spawn(move || -> Result<_, Errno> {
            let report = StartupReport::collect(apply_current_thread(&thread_cfg));
            let mut stats = CycleStats::new(thread_cfg.max_consecutive_overruns);
            let mut timer = PeriodicTimer::start(period_ns)?;
            for cycle in 1..=cycles {
                let wake = timer.wait()?;
                stats.record(&wake);
                sink.push(CycleSample::new(cycle, &wake));
            }
            Ok((
                report,
                stats.counters(),
                sink.dropped(),
                timer.interruptions(),
            ))
        })
        .map_err(SelftestError::Spawn)?;
    while !rt_thread.is_finished() {
        recorder.drain();
        thread::sleep(DRAIN_INTERVAL);
    }
    let (report, counters, dropped_samples, signal_interruptions) =
        rt_thread.join().map_err(|_| SelftestError::Panicked)??;
    recorder.drain();
    Ok(SelftestResult {
        schema_version: SELFTEST_SCHEMA_VERSION,
        samples: recorder.received(),
        gate: report.gate(),
        report,
        period_ns,
        cycles: counters,
        wakeup_latency_us: recorder.latency(),
        exec_time_us: recorder.exec_time(),
        dropped_samples,
        signal_interruptions,
    })
}

impl SelftestResult {
    /// Whether the machine passed: the gate passed and no deadline fault occurred.
    pub fn passed(&self) -> bool {
        self.gate.passed() && self.cycles.deadline_faults == 0
    }
}

impl fmt::Display for SelftestResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.cycles;
        writeln!(f, "{}", self.report)?;
        writeln!(
            f,
            "selftest: {} cycles at {} us",
            c.cycles,
            self.period_ns as f64 / 1e3
        )?;
        let n = self.samples;
        writeln!(
            f,
            "  wake-up latency   {} ({n} samples)",
            self.wakeup_latency_us
        )?;
        writeln!(f, "  execution time    {} ({n} samples)", self.exec_time_us)?;
        writeln!(
            f,
            "  deadlines         {} overruns, {} missed deadlines, worst run {}, {} deadline faults",
            c.overruns, c.missed_deadlines, c.worst_consecutive_missed, c.deadline_faults
        )?;
        writeln!(
            f,
            "  samples           {} dropped, {} signal interruptions",
            self.dropped_samples, self.signal_interruptions
        )?;
        let verdict = match (self.gate.passed(), c.deadline_faults) {
            (true, 0) => "PASS".to_owned(),
            (false, _) => "FAIL: the start-up gate failed".to_owned(),
            (true, n) => format!("FAIL: {n} deadline faults"),
        };
        write!(f, "selftest          {verdict}")
    }
}
