//! `--bus memory`: the simulated joint behind the in-memory bus (`ehs_node::sim`), closed
//! around ehsd's own control loop: its control core under its real-time loop on its
//! schedule (`ehs_loop::rt::run`, whose `ehs_rt::PeriodicTimer` skips missed deadlines),
//! armed and started through the loop's rings as the daemon's supervisor does
//! (`ehs_loop::session`). The core has every check of the daemon: sensor age, deadline
//! faults, limits, tracking. In real time the loop is paced by `CLOCK_MONOTONIC` and the
//! joint runs in lock-step on the loop's simulated time, as in the daemon's sim backend;
//! with `--fast` the pacing clock is simulated too.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Context as _, bail};
use ehs_config::Config;
use ehs_link::ControllerLink;
use ehs_loop::core::{Core, CoreConfig, SharedTrajectory};
use ehs_loop::rt::Clocks;
use ehs_loop::session::{self, Ending, Outcome};
use ehs_loop::telemetry::{CycleRecord, StateCode};
use ehs_node::clock::monotonic_now;
use ehs_node::record::WallClock;
use ehs_node::report;
use ehs_node::sim::{SimBus, SimJoint, SimOutputs};
use ehs_protocol::ProtocolConfig;
use ehs_rt::{MonotonicClock, RtConfig, SimulatedClock};
use ehs_safety::FaultKind;
use serde_json::{Value, json};

use crate::args::Args;
use crate::outputs;

/// Interface name written in the record of a memory-bus run.
const MEMORY_IFACE: &str = "mem0";
/// Deadlines missed in a row that make a deadline fault without `--config`: the sim
/// backend's (`config/sim.toml`), not a real joint's 2. In lock-step a stall of the
/// machine pauses joint and controller together, so it cannot hurt the simulated
/// joint; the stats still count every missed deadline.
const LOCK_STEP_OVERRUNS: u32 = 100;
/// Errors are taken from this long after the start on (as in ehs-sim: the start-up
/// transient is excluded), s.
const SETTLE_S: f64 = 1.0;

/// Tracking error of the true angle against the reference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Tracking {
    samples: u64,
    sum_sq_rad2: f64,
    peak_rad: f64,
}

impl Tracking {
    fn add(&mut self, error_rad: f64) {
        self.samples += 1;
        self.sum_sq_rad2 += error_rad * error_rad;
        self.peak_rad = self.peak_rad.max(error_rad.abs());
    }

    fn json(&self) -> Value {
        let any = self.samples > 0;
        let rms = (self.sum_sq_rad2 / self.samples.max(1) as f64).sqrt();
        json!({
            "samples": self.samples,
            "rms_error_deg": any.then(|| rms.to_degrees()),
            "peak_error_deg": any.then(|| self.peak_rad.to_degrees()),
        })
    }
}

/// Runs the closed loop for `--duration` and reports it.
pub(crate) fn memory(
    args: &Args,
    config: &Config,
    proto: &ProtocolConfig,
    joint: &SimJoint,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let Some(duration) = args.duration else {
        bail!("--bus memory needs --duration S");
    };
    // Simulated time starts at 0 with --fast, else at the monotonic now (so that the
    // record and the trace line up with other processes).
    let start = match args.fast {
        true => Duration::ZERO,
        false => monotonic_now().context("CLOCK_MONOTONIC")?,
    };
    let control = SimulatedClock::new(u64::try_from(start.as_nanos()).context("clock")?);
    let (frames, trace, outputs) = outputs::start(
        &outputs::Paths::of(args, None),
        MEMORY_IFACE,
        WallClock::anchored(start),
    )?;
    let bus = SimBus::with_outputs(
        joint,
        proto,
        config.controller.period_s,
        control.clone(),
        SimOutputs { frames, trace },
    )?;
    let rt = match args.config {
        Some(_) => config.realtime.clone(),
        None => RtConfig {
            max_consecutive_overruns: LOCK_STEP_OVERRUNS,
            ..config.realtime.clone()
        },
    };
    let core = control_core(config, proto, bus, rt.max_consecutive_overruns)?;
    let mut tracking = Tracking::default();
    let mut started_s = None;
    let track = |r: &CycleRecord| {
        if r.state == StateCode::Running && r.t_s - *started_s.get_or_insert(r.t_s) >= SETTLE_S {
            tracking.add(r.theta_true_rad - r.ref_rad);
        }
    };
    let rt = &rt;
    let run_s = duration.as_secs_f64();
    let outcome = match args.fast {
        true => {
            let clocks = Clocks {
                wall: control.clone(),
                control,
            };
            session::run(core, clocks, rt, run_s, stop, track)
        }
        false => {
            let clocks = Clocks {
                wall: MonotonicClock,
                control,
            };
            session::run(core, clocks, rt, run_s, stop, track)
        }
    };
    let mut outcome = outcome.context("the real-time loop failed")?;
    outcome
        .exit
        .joints
        .first_mut()
        .link_mut()
        .bus_mut()
        .close_outputs();
    let mut stats = json!({
        "mode": "memory",
        "simulated_time": args.fast,
        "timing": report::timing_json(&outcome.exit.counters),
        "controller": controller_json(&outcome),
        "tracking": tracking.json(),
    });
    let bus = outcome.exit.joints.first().link().bus();
    stats["node"] = report::node_json(bus.node(), bus.node_link());
    let lost = (bus.node_link().bus().lost(), bus.trace_lost());
    let finished = outputs::finish(outputs, lost.0, lost.1, &mut stats);
    outputs::write_stats(args.stats.as_deref(), "", &stats)?;
    finished?;
    check(&outcome)
}

/// The daemon's control core for `config` over `bus`, recording the joint's true angle;
/// a deadline fault after `max_overruns` missed periods in a row.
fn control_core(
    config: &Config,
    proto: &ProtocolConfig,
    bus: SimBus,
    max_overruns: u32,
) -> anyhow::Result<Core<SimBus>> {
    let trajectory = config
        .reference
        .trajectory
        .build_within(&config.reference, &config.path_limits())?;
    let truth = bus.truth();
    let link = ControllerLink::new(bus, proto).map_err(|e| anyhow::anyhow!("[bus] {e}"))?;
    let mut core = Core::new(
        link,
        CoreConfig::from_config(config),
        SharedTrajectory(Arc::from(trajectory)),
        max_overruns,
        Arc::new(AtomicBool::new(false)),
    );
    core.set_truth(truth);
    Ok(core)
}

/// The controller's part of the stats: its state and fault, how the run ended, its link.
fn controller_json(outcome: &Outcome<SimBus>) -> Value {
    let core = outcome.exit.joints.first();
    let state = StateCode::from(&core.state());
    let fault = core.state().latched().map(|f| f.kind);
    let mut out = json!({
        "state": state.name(),
        "fault_code": fault.map(FaultKind::code),
        "fault": fault.map(|k| format!("{k:?}")),
        "cycles": outcome.exit.counters.cycles,
        "ending": ending(&outcome.ending),
        "started_at_s": outcome.started_s,
    });
    report::merge(&mut out, report::link_json(core.link()));
    out
}

/// How the run ended, in words.
fn ending(ending: &Ending) -> String {
    let fault = |r: &CycleRecord| match FaultKind::from_code(r.fault_code) {
        Some(k) => format!("E{} {k:?}: {}", r.fault_code, k.reason()),
        None => format!("E{}", r.fault_code),
    };
    match ending {
        Ending::Completed => "completed".into(),
        Ending::Stopped => "stopped by a signal".into(),
        Ending::Tripped(r) => format!("{} at t = {:.3} s ({})", r.state.name(), r.t_s, fault(r)),
        Ending::Refused(command, why) => format!("{command:?} refused: {why}"),
        Ending::NeverRan(r) => format!(
            "never running within the run (state {} at t = {:.3} s)",
            r.state.name(),
            r.t_s
        ),
    }
}

/// An error unless the loop ran to its end (or a signal) with the node healthy.
fn check(outcome: &Outcome<SimBus>) -> anyhow::Result<()> {
    let node = outcome.exit.joints.first().link().bus().node();
    let ran = matches!(outcome.ending, Ending::Completed | Ending::Stopped);
    if !ran || node.deadman_latched() || node.heartbeat_lost() {
        bail!(
            "the closed loop stopped: controller {}; node {:?} ({})",
            ending(&outcome.ending),
            node.node_state(),
            node.fault().name().unwrap_or("no fault")
        );
    }
    Ok(())
}
