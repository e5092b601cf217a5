//! E-stop reaction of the real control loop (`ehs_loop::rt::run`), on simulated time: the
//! loop runs on the test's thread with wall and control clock simulated
//! (`rig::stepped`), so what it does cannot depend on the machine.
//!
//! 1000 e-stops per path in one run (arm, start, e-stop, reset, again), at random phases
//! of the cycle after the edges of its halves, through the operator's e-stop flag (what
//! `ehsctl estop` sets from the socket thread) and through an engaged e-stop frame
//! arriving on the bus. Each must be in the valve command of the check that follows it:
//! at the next half-period instant (so within half a period), zero current, not active.
//! The state latches e-stopped with the path's code, and nothing energises the valve
//! afterwards, through the reset and the re-arming, until the next start. How fast the
//! real loop does this on a given machine is measured by `cargo xtask daemon-check`, not
//! here.
//!
//! The socket path's own part is tested over a real Unix socket: its handler sets the
//! e-stop flag itself, without the supervisor.

mod rig;

use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use ehs_loop::core::Command;
use ehs_loop::telemetry::StateCode;
use ehs_protocol::{EStop, EStopCause, EStopSource, Message, ValveMode};
use ehs_safety::FaultKind;
use ehs_socket::{Client, Request, Server};
use ehsd::control_socket::SocketHandler;
use rig::rng::Rng;
use rig::setup::PERIOD_NS;
use rig::stepped::{Action, Outcome, Stepped};

const TRIALS: usize = 1000;
const HALF_NS: u64 = PERIOD_NS / 2;
/// How long a trial may wait for a state before the run is declared stuck.
const STUCK_NS: u64 = 1_000_000_000;

/// The phases of the trials within two periods: the edges of the half periods first,
/// then random ones.
fn phases(seed: u64) -> Vec<u64> {
    let edges = [
        0,
        1,
        HALF_NS - 1,
        HALF_NS,
        HALF_NS + 1,
        PERIOD_NS - 1,
        PERIOD_NS,
    ];
    let mut rng = Rng(seed);
    let random = std::iter::repeat_with(|| rng.below(2 * PERIOD_NS));
    edges.into_iter().chain(random).take(TRIALS).collect()
}

/// When the driver did what, ns of simulated time.
#[derive(Debug, Default)]
struct Log {
    starts: Vec<u64>,
    requests: Vec<u64>,
    resets: Vec<u64>,
    stuck: Option<String>,
}

#[derive(Clone, Copy, Debug)]
enum Stage {
    Idle,
    Arming,
    Starting,
    Requested(u64),
    Resetting,
    Done,
}

/// Runs one trial per phase in one loop: arm, start, the request at its phase two
/// periods into running, reset three periods after it, again.
fn run_trials(request: Action, phases: Vec<u64>) -> (Outcome, Log) {
    let log = Rc::new(RefCell::new(Log::default()));
    let mut s = Stepped::new();
    let (mut stage, mut since, mut trial) = (Stage::Idle, 0, 0);
    let driver_log = log.clone();
    s.drive(move |now, state| {
        let mut log = driver_log.borrow_mut();
        let next = match (stage, state) {
            // Arm once sensor frames flow, as the daemon does.
            (Stage::Idle, StateCode::Disabled) if now >= 10 * PERIOD_NS => {
                Some((Stage::Arming, now, Action::Command(Command::Arm)))
            }
            (Stage::Arming, StateCode::Armed) => {
                log.starts.push(now);
                Some((Stage::Starting, now, Action::Command(Command::Start)))
            }
            (Stage::Starting, StateCode::Running) => {
                let t_req = now + 2 * PERIOD_NS + phases[trial];
                log.requests.push(t_req);
                Some((Stage::Requested(t_req), t_req, request))
            }
            (Stage::Requested(t_req), StateCode::EStopped) if now >= t_req + 3 * PERIOD_NS => {
                log.resets.push(now);
                Some((Stage::Resetting, now, Action::Command(Command::Reset)))
            }
            (Stage::Resetting, StateCode::Disabled) => {
                trial += 1;
                if trial == phases.len() {
                    Some((Stage::Done, now, Action::Stop))
                } else {
                    Some((Stage::Arming, now, Action::Command(Command::Arm)))
                }
            }
            (Stage::Done, _) => None,
            _ if now > since + STUCK_NS => {
                log.stuck = Some(format!("trial {trial}: {stage:?} in state {state:?}"));
                Some((Stage::Done, now, Action::Stop))
            }
            _ => None,
        };
        next.map(|(s, at, action)| {
            (stage, since) = (s, now);
            (at, action)
        })
    });
    let outcome = s.run();
    let log = Rc::try_unwrap(log).expect("one owner").into_inner();
    assert_eq!(log.stuck, None);
    assert_eq!(log.requests.len(), TRIALS);
    (outcome, log)
}

/// Each e-stop is in the command of the check that follows it and latches `fault`;
/// the valve stays off, through the reset and the re-arming, until the next start.
fn check(path: &str, run: &Outcome, log: &Log, fault: FaultKind) {
    for (i, &t_req) in log.requests.iter().enumerate() {
        let until = log.starts.get(i + 1).copied().unwrap_or(u64::MAX);
        let before = run
            .commands
            .iter()
            .rfind(|c| c.t_ns < t_req)
            .expect("commands");
        assert_eq!(
            before.mode,
            ValveMode::Active,
            "{path} trial {i}: the valve was not driven before the e-stop"
        );
        let after: Vec<_> = run
            .commands
            .iter()
            .filter(|c| c.t_ns >= t_req && c.t_ns < until)
            .collect();
        let check_ns = t_req.next_multiple_of(HALF_NS);
        assert_eq!(
            after.first().map(|c| c.t_ns),
            Some(check_ns),
            "{path} trial {i}: requested at phase {} ns of the period, its first command \
             is not at the next half-period check",
            t_req % PERIOD_NS
        );
        assert!(
            after
                .iter()
                .all(|c| c.mode != ValveMode::Active && c.current_a == 0.0),
            "{path} trial {i}: the valve was energised after the e-stop: {after:?}"
        );
        let latched = run.records.iter().filter(|r| {
            let t_ns = (r.t_s * 1e9).round() as u64;
            t_ns >= check_ns && t_ns < log.resets[i]
        });
        assert!(
            latched
                .clone()
                .all(|r| r.state == StateCode::EStopped && r.fault_code == fault.code())
                && latched.count() >= 3,
            "{path} trial {i}: not latched e-stopped ({fault:?}) until the reset"
        );
    }
}

#[test]
fn an_operator_estop_at_any_phase_is_in_the_command_of_the_next_half_period_check() {
    let (run, log) = run_trials(Action::EStopFlag, phases(0x9E37_79B9_7F4A_7C15));
    check("operator flag", &run, &log, FaultKind::EStopOperator);
}

#[test]
fn an_estop_frame_at_any_phase_is_in_the_command_of_the_next_half_period_check() {
    let protocol = rig::setup::protocol(&rig::setup::plant());
    let engaged = EStop {
        source: EStopSource::ExternalButton,
        cause: EStopCause::ButtonPressed,
        engaged: true,
    };
    let encoded = ehs_protocol::encode(&Message::EStop(engaged), 0, &protocol).expect("encode");
    let frame = ehs_can::Frame::from_array(encoded.id, encoded.data);
    let (run, log) = run_trials(Action::Arrive(frame), phases(0xD1B5_4A32_D192_ED03));
    check("e-stop frame", &run, &log, FaultKind::EStopBus);
}

#[test]
fn the_socket_handler_sets_the_estop_flag_itself_without_the_supervisor() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("ehsd.sock");
    let server = Server::bind(&path, 0o600, None).expect("bind");
    let estop = Arc::new(AtomicBool::new(false));
    // Nobody answers the supervisor's channel: a request routed there would wait for
    // the supervisor and fail.
    let (handler, requests) = SocketHandler::new(estop.clone(), Arc::new(Default::default()));
    let stop = Arc::new(AtomicBool::new(false));
    let server_stop = stop.clone();
    let server = std::thread::spawn(move || server.serve(handler, &server_stop).expect("serve"));
    let mut client = Client::connect(&path).expect("connect");
    let (response, _) = client.request(&Request::Estop).expect("estop request");
    assert!(response.is_ok(), "{response:?}");
    assert!(
        estop.load(Ordering::Acquire),
        "the flag is set by the socket thread"
    );
    assert!(
        requests.try_recv().is_err(),
        "the e-stop went to the supervisor"
    );
    stop.store(true, Ordering::Release);
    drop(client);
    server.join().expect("server");
}
