//! Real-time groundwork for the ehsd 1 kHz control thread.
//!
//! * Start-up: [`apply_current_thread`] tunes the heap, locks memory, pins the CPU,
//!   pre-faults the stack and sets SCHED_FIFO, reporting every step; a
//!   [`StartupReport`] adds what the machine offers and its [`Gate`] decides whether
//!   the controller may arm ([`RtConfig::on_gate_failure`]).
//! * The loop: [`PeriodicTimer`] sleeps to absolute `CLOCK_MONOTONIC` deadlines,
//!   measures wake-up latency and execution time, and detects overruns;
//!   [`CycleStats`] judges deadlines on the RT thread. Neither allocates, locks, logs
//!   or blocks (beyond the sleep itself). [`SimulatedClock`] is simulated time for a
//!   loop in lock-step with a simulated plant, and for deterministic tests;
//!   [`SharedF64`] a value another thread reads without a lock.
//! * Histograms: [`SampleSink`] ships fixed-size [`CycleSample`]s through a wait-free
//!   ring to a non-RT [`SampleRecorder`] that keeps p50/p99/p99.9/max.
//! * [`selftest`]: the loop without I/O, to compare with `cyclictest`.
//!
//! Times are ns (`u64`) inside; summaries are µs. See `docs/realtime.md`.

mod apply;
mod config;
mod probe;
mod report;
mod selftest;
mod shared_f64;
mod simulated;
mod stats;
mod timer;

pub use apply::{Policy, RtReport, Scheduling, Step, apply_current_thread};
pub use config::{
    Invalid, MAX_CONSECUTIVE_OVERRUNS, MAX_CPU_LATENCY_LIMIT_US, MAX_PERIOD_S,
    MAX_PREFAULT_STACK_BYTES, MIN_PERIOD_S, OnGateFailure, RtConfig,
};
pub use probe::{CpuCgroup, CpuGovernor, KernelCmdline, Rlimit, SystemInfo};
pub use report::{ArmDecision, Gate, StartupReport};
pub use selftest::{SELFTEST_SCHEMA_VERSION, SelftestError, SelftestResult, selftest};
pub use shared_f64::SharedF64;
pub use simulated::SimulatedClock;
pub use stats::{
    ChannelError, CycleCounters, CycleSample, CycleStats, Deadline, Percentiles, SampleRecorder,
    SampleSink, sample_channel,
};
pub use timer::{Clock, MonotonicClock, PeriodicTimer, Wake};
