//! The daemon's threads: the control core over the configured backend on the control
//! thread (its start-up report and the gate's decision), and the control socket's thread.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};
use crossbeam_channel::Receiver;
use ehs_can::CanBus;
use ehs_config::{Config, JointConfig};
use ehs_link::ControllerLink;
use ehs_rt::{ArmDecision, Clock, CycleCounters, MonotonicClock, StartupReport};
use ehs_socket::{Access, Server, SocketLimits};
use tracing::{error, info, warn};

use crate::control_socket::{Pending, Snapshot, SocketHandler};
use ehs_loop::core::{Core, CoreConfig, SharedTrajectory};
use ehs_loop::joints::Joints;
use ehs_loop::rt::{self, Channels, Clocks, Shared};
use ehs_protocol::ProtocolConfig;

/// What the control thread hands back when its loop ends.
pub(crate) struct ControlExit {
    /// Deadline counters.
    pub counters: CycleCounters,
    /// Everything the loop owned (`rt::Exit`: the core with the bus, the rings), whatever
    /// the backend's types: freed by the supervisor, not the control thread.
    _owned: Box<dyn Send>,
}

/// The control thread: it hands back what the loop owned, or why it failed.
pub(crate) type ControlThread = JoinHandle<Result<ControlExit, String>>;

/// The control socket's thread and what the supervisor shares with it.
pub(crate) struct SocketThread {
    /// Requests for the supervisor (everything but e-stops).
    pub requests: Receiver<Pending>,
    /// The newest telemetry line, for streaming clients.
    pub snapshot: Arc<Mutex<Snapshot>>,
    /// Ends the thread.
    pub stop: Arc<AtomicBool>,
    /// The socket thread, until it is joined.
    pub thread: Option<JoinHandle<()>>,
}

/// The control core of `joint` over `bus` (a backend's), speaking `protocol` (the
/// joint's node's).
pub(crate) fn control_core<B: CanBus>(
    config: &Config,
    joint: &JointConfig,
    protocol: &ProtocolConfig,
    trajectory: &SharedTrajectory,
    shared: &Shared,
    bus: B,
) -> Result<Core<B>> {
    let link = ControllerLink::new(bus, protocol)
        .map_err(|e| anyhow::anyhow!("[bus] protocol of joint '{}': {e}", joint.name))?;
    Ok(Core::new(
        link,
        CoreConfig::for_joint(config, joint),
        trajectory.clone(),
        config.realtime.max_consecutive_overruns,
        shared.estop.clone(),
    ))
}

/// Starts the control thread (SCHED_FIFO, locked memory, ...: the start-up report) on
/// `core`, paced by the monotonic clock and acting on `control_clock`, and waits for its
/// report; whether the run is degraded. Instantiated once per backend.
pub(crate) fn spawn_control<B, C>(
    joints: Joints<B>,
    control_clock: C,
    config: &Config,
    channels: Channels,
    shared: &Arc<Shared>,
) -> Result<(ControlThread, bool)>
where
    B: CanBus + Send + 'static,
    C: Clock + Send + 'static,
{
    let (report_tx, report_rx) = crossbeam_channel::bounded::<(StartupReport, ArmDecision)>(1);
    let rt_config = config.realtime.clone();
    let thread_shared = shared.clone();
    let thread = std::thread::Builder::new()
        .name("ehsd-control".into())
        .stack_size(4 << 20)
        .spawn(move || {
            let mut joints = joints;
            let report = StartupReport::collect(ehs_rt::apply_current_thread(&rt_config));
            let decision = report.gate().decision(rt_config.on_gate_failure);
            for core in joints.cores_mut() {
                core.set_arm_allowed(decision != ArmDecision::Refuse);
            }
            let _ = report_tx.send((report, decision));
            let clocks = Clocks {
                wall: MonotonicClock,
                control: control_clock,
            };
            let exit = rt::run(joints, clocks, &rt_config, channels, &thread_shared)
                .map_err(|e| e.to_string())?;
            Ok(ControlExit {
                counters: exit.counters,
                _owned: Box::new(exit),
            })
        })
        .context("cannot start the control thread")?;
    let (report, decision) = report_rx
        .recv_timeout(Duration::from_secs(10))
        .context("the control thread did not report its start-up")?;
    info!("start-up report:\n{report}");
    let degraded = match decision {
        ArmDecision::Arm => false,
        ArmDecision::ArmDegraded => {
            warn!("start-up gate failed: running DEGRADED (on_gate_failure = \"degraded\")");
            true
        }
        ArmDecision::Refuse => {
            error!("start-up gate failed: arming is refused (on_gate_failure = \"refuse\")");
            false
        }
    };
    Ok((thread, degraded))
}

/// Opens the control socket and starts its thread: e-stops go straight to the control
/// thread's flag, everything else to the supervisor.
pub(crate) fn serve_socket(config: &Config, shared: &Shared) -> Result<SocketThread> {
    let names = config.joints().iter().map(|j| (j.name.clone(), None));
    let snapshot = Arc::new(Mutex::new(names.collect::<Snapshot>()));
    let (handler, requests) = SocketHandler::new(shared.estop.clone(), snapshot.clone());
    let daemon = &config.daemon;
    let group = Some(daemon.socket_group.clone()).filter(|g| !g.is_empty());
    let operators = Some(daemon.operator_group.as_str()).filter(|g| !g.is_empty());
    // A socket path held by something else, a link, an unknown group: a restart cannot
    // help, so these are refused starts (78), not errors systemd would restart.
    let access = Access::for_daemon(operators)
        .context("[daemon] operator_group")
        .map_err(super::exit::refused)?;
    let limits = SocketLimits {
        connections_per_uid: daemon.socket_connections_per_uid,
        idle_timeout: Duration::from_secs_f64(daemon.socket_idle_timeout_s),
    };
    let server = Server::bind(&daemon.socket_path, ehs_socket::DEFAULT_SOCKET_MODE, group)
        .context("cannot open the control socket ([daemon] socket_path)")
        .map_err(super::exit::refused)?
        .with_access(access)
        .with_limits(limits);
    info!(
        path = %daemon.socket_path,
        operators = server.operators(),
        "control socket ready"
    );
    let stop = Arc::new(AtomicBool::new(false));
    let stop_flag = stop.clone();
    let thread = std::thread::Builder::new()
        .name("ehsd-socket".into())
        .spawn(move || {
            if let Err(e) = server.serve(handler, &stop_flag) {
                error!("control socket failed: {e}");
            }
        })
        .context("cannot start the control socket thread")?;
    Ok(SocketThread {
        requests,
        snapshot,
        stop,
        thread: Some(thread),
    })
}
