//! ehsd's own control loop in this test process, against the ehs-node process over
//! vcan0: the control core under the real-time loop (`ehs_loop::rt::run`, whose
//! `ehs_rt::PeriodicTimer` skips missed deadlines and never bursts), armed and started
//! through its rings as the daemon's supervisor does (`ehs_loop::session`), with every
//! check of the daemon (sensor age, deadline faults, limits, tracking).

use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use ehs_can::SocketCanBus;
use ehs_config::Config;
use ehs_link::ControllerLink;
use ehs_loop::core::{Core, CoreConfig, SharedTrajectory};
use ehs_loop::rt::Clocks;
use ehs_loop::session::{self, Outcome};
use ehs_loop::telemetry::CycleRecord;
use ehs_rt::{Clock, MonotonicClock};
use ehs_vcan_tests::cpus::{LOOP_CPU, on_cpu};
use nix::errno::Errno;

/// CLOCK_MONOTONIC, remembering its first reading: the loop's time 0 (the loop reads
/// its control clock first of all).
#[derive(Default)]
struct Anchored {
    first_ns: Cell<Option<u64>>,
}

impl Clock for &Anchored {
    fn now_ns(&self) -> Result<u64, Errno> {
        let now = MonotonicClock.now_ns()?;
        self.first_ns.set(Some(self.first_ns.get().unwrap_or(now)));
        Ok(now)
    }

    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        MonotonicClock.sleep_until_ns(deadline_ns)
    }
}

/// What a run of the loop did.
pub(crate) struct LoopRun {
    /// How it ended, and what the loop owned (the core, its link's counters).
    pub outcome: Outcome<SocketCanBus>,
    /// Every period's record.
    pub records: Vec<CycleRecord>,
    /// CLOCK_MONOTONIC at the loop's time 0 (the records' `t_s`), ns.
    pub t0_ns: u64,
    /// The reference the core tracks (after its blend from the measured angle).
    pub trajectory: SharedTrajectory,
}

/// Runs `config`'s control core over `link` for `seconds` (arming included), on the
/// loop's CPU, paced by and acting on CLOCK_MONOTONIC as the daemon does on a real bus.
pub(crate) fn run_loop(
    config: &Config,
    link: ControllerLink<SocketCanBus>,
    seconds: f64,
) -> LoopRun {
    let trajectory = config
        .reference
        .trajectory
        .build_within(&config.reference, &config.path_limits())
        .expect("trajectory");
    let trajectory = SharedTrajectory(Arc::from(trajectory));
    let core = Core::new(
        link,
        CoreConfig::from_config(config),
        trajectory.clone(),
        config.realtime.max_consecutive_overruns,
        Arc::new(AtomicBool::new(false)),
    );
    let control = Anchored::default();
    let clocks = Clocks {
        wall: MonotonicClock,
        control: &control,
    };
    // Room for every record: nothing grows on the loop's thread.
    let mut records = Vec::with_capacity((seconds * 1000.0) as usize + 100);
    let stop = AtomicBool::new(false);
    let outcome = on_cpu(LOOP_CPU, || {
        session::run(core, clocks, &config.realtime, seconds, &stop, |r| {
            records.push(*r)
        })
    })
    .expect("CLOCK_MONOTONIC");
    LoopRun {
        outcome,
        records,
        t0_ns: control.first_ns.get().expect("the loop read its clock"),
        trajectory,
    }
}
