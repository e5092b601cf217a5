//! E-stop latency of the real control loop, measured (never asserted):
//!
//! ```sh
//! cargo bench -p ehsd --bench estop_latency [-- --trials N] [--json FILE]
//! ```
//!
//! The loop runs as the daemon runs its sim backend: `ehs_loop::rt::run` on its own thread at
//! SCHED_FIFO (where permitted), paced by the monotonic clock, the simulated joint behind
//! the bus in lock-step. Two paths, N trials each (1000 by default) at random points of
//! the cycle: `ehsctl estop` through a real Unix socket to the daemon's socket handler
//! (timed from the moment the daemon's socket thread has the request; the client's whole
//! trip is reported too), and an engaged e-stop frame arriving on the bus. Each trial
//! times the request against the first zero-current, non-active valve command on the
//! bus, and the part of that beyond the loop's scheduled check (the first half-period
//! deadline after the request): the loop's wake-up latency and work, to be compared with
//! cyclictest's wake-up latency in the same minute (`cargo xtask daemon-check` does).

#[path = "../tests/rig/mod.rs"]
mod rig;

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread;
use std::time::Duration;

use anyhow::{Context as _, Result, bail};
use ehs_loop::telemetry::StateCode;
use ehs_protocol::{EStop, EStopCause, EStopSource, Message, ValveMode};
use ehs_rt::{Clock, MonotonicClock, Percentiles};
use ehs_socket::{Client, Handler, Request, Response, Server, TelemetryLine};
use ehsd::control_socket::SocketHandler;
use nix::errno::Errno;
use rig::live::{Event, Loop, Recorder, now_ns};
use rig::rng::Rng;
use rig::setup::PERIOD_NS;
use rtrb::{Consumer, Producer, RingBuffer};
use serde::Serialize;

/// The monotonic clock, logging every deadline the loop sleeps to: the schedule of its
/// checks (each period's start and middle).
struct Scheduled {
    deadlines: RefCell<Producer<u64>>,
}

impl Clock for Scheduled {
    fn now_ns(&self) -> Result<u64, Errno> {
        MonotonicClock.now_ns()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        let _ = self.deadlines.borrow_mut().push(deadline_ns);
        MonotonicClock.sleep_until_ns(deadline_ns)
    }
}

/// The loop, its bus log and its check schedule.
struct Bench {
    lp: Loop,
    recorder: Recorder,
    deadlines: Consumer<u64>,
}

impl Bench {
    fn start() -> Self {
        let (tx, deadlines) = RingBuffer::new(1 << 16);
        let wall = Scheduled {
            deadlines: RefCell::new(tx),
        };
        let (lp, recorder) = Loop::recording(wall);
        Self {
            lp,
            recorder,
            deadlines,
        }
    }

    /// Drives the joint with a clean log.
    fn drive(&mut self) {
        self.recorder.events();
        while self.deadlines.pop().is_ok() {}
        self.lp.drive();
    }

    /// Waits for the e-stop to latch, measures the trial from `t_req_ns`, resets.
    fn measure_and_reset(&mut self, t_req_ns: u64) -> Result<Trial> {
        self.lp.wait_for(StateCode::EStopped);
        thread::sleep(Duration::from_millis(1));
        let events = self.recorder.events();
        let mut checks = Vec::new();
        while let Ok(d) = self.deadlines.pop() {
            checks.push(d);
        }
        let zero = events.iter().find_map(|e| match e {
            Event::Sent(t, f) if *t >= t_req_ns => self
                .recorder
                .command_mode(f)
                .filter(|(mode, _)| *mode != ValveMode::Active)
                .map(|(_, current_a)| (*t, current_a)),
            _ => None,
        });
        let Some((t_zero_ns, current_a)) = zero else {
            bail!("no zero-current command after the e-stop");
        };
        if current_a != 0.0 {
            bail!("the stop command carries {current_a} A");
        }
        let check_ns = checks
            .into_iter()
            .find(|d| *d >= t_req_ns)
            .context("no check after the request")?;
        self.lp.reset();
        Ok(Trial {
            latency_ns: t_zero_ns - t_req_ns,
            beyond_check_ns: t_zero_ns.saturating_sub(check_ns),
        })
    }
}

/// One trial, ns.
struct Trial {
    latency_ns: u64,
    beyond_check_ns: u64,
}

/// The percentiles of a sample of ns, µs (to 0.1 us).
fn percentiles(mut ns: Vec<u64>) -> Percentiles {
    ns.sort_unstable();
    let q =
        |p: f64| (ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 / 100.0).round() / 10.0;
    Percentiles {
        p50: q(0.5),
        p99: q(0.99),
        p999: q(0.999),
        max: q(1.0),
    }
}

/// One path's figures.
#[derive(Serialize)]
struct PathReport {
    trials: usize,
    /// Request to the first zero-current command.
    latency_us: Percentiles,
    /// Trials within one period.
    within_period: usize,
    /// The zero-current command after the loop's scheduled check.
    beyond_check_us: Percentiles,
}

impl PathReport {
    fn of(trials: &[Trial]) -> Self {
        Self {
            trials: trials.len(),
            latency_us: percentiles(trials.iter().map(|t| t.latency_ns).collect()),
            within_period: trials.iter().filter(|t| t.latency_ns <= PERIOD_NS).count(),
            beyond_check_us: percentiles(trials.iter().map(|t| t.beyond_check_ns).collect()),
        }
    }
}

/// The version of the JSON document (`schema_version`).
const SCHEMA_VERSION: u32 = 2;

/// The JSON document.
#[derive(Serialize)]
struct Report {
    schema_version: u32,
    period_us: f64,
    /// `ehsctl estop`, from the daemon's socket thread.
    socket: PathReport,
    /// `ehsctl estop`, from the client (through the kernel and the socket thread).
    socket_client_to_valve_us: Percentiles,
    /// Client to valve within one period.
    socket_client_within_period: usize,
    /// An engaged e-stop frame on the bus, from its arrival.
    bus_frame: PathReport,
}

/// Waits a random time within two periods: the request lands anywhere in the cycle.
fn random_phase(rng: &mut Rng) {
    thread::sleep(Duration::from_nanos(rng.below(2 * PERIOD_NS)));
}

/// The daemon's socket handler, stamping the time an e-stop request reaches it.
struct Stamped<H> {
    inner: H,
    at_ns: Arc<AtomicU64>,
}

impl<H: Handler> Handler for Stamped<H> {
    fn handle(&self, req: Request) -> Response {
        if req == Request::Estop {
            self.at_ns.store(now_ns(), Ordering::Release);
        }
        self.inner.handle(req)
    }

    fn telemetry(&self, joint: Option<&str>) -> Result<Option<TelemetryLine>, String> {
        self.inner.telemetry(joint)
    }
}

/// `ehsctl estop` through a real socket: the daemon's part, and client to valve.
fn socket_path(trials: usize) -> Result<(Vec<Trial>, Vec<u64>)> {
    let mut bench = Bench::start();
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("ehsd.sock");
    let server = Server::bind(&path, 0o600, None)?;
    let (handler, _requests) =
        SocketHandler::new(bench.lp.shared.estop.clone(), Arc::new(Default::default()));
    let handled_ns = Arc::new(AtomicU64::new(0));
    let handler = Stamped {
        inner: handler,
        at_ns: handled_ns.clone(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let server_stop = stop.clone();
    let server = thread::spawn(move || server.serve(handler, &server_stop));
    let mut client = Client::connect(&path)?;
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut daemon, mut client_to_valve) = (Vec::new(), Vec::new());
    for _ in 0..trials {
        bench.drive();
        random_phase(&mut rng);
        let t_sent = now_ns();
        let (response, _) = client.request(&Request::Estop)?;
        if !response.is_ok() {
            bail!("e-stop refused: {response:?}");
        }
        let t_handled = handled_ns.load(Ordering::Acquire);
        let trial = bench.measure_and_reset(t_handled)?;
        client_to_valve.push(trial.latency_ns + t_handled.saturating_sub(t_sent));
        daemon.push(trial);
    }
    stop.store(true, Ordering::Release);
    drop(client);
    server
        .join()
        .map_err(|_| anyhow::anyhow!("socket server panicked"))??;
    Ok((daemon, client_to_valve))
}

/// An engaged e-stop frame arriving on the bus.
fn bus_path(trials: usize) -> Result<Vec<Trial>> {
    let mut bench = Bench::start();
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let mut out = Vec::new();
    for i in 0..trials {
        bench.drive();
        let engaged = EStop {
            source: EStopSource::ExternalButton,
            cause: EStopCause::ButtonPressed,
            engaged: true,
        };
        let encoded = ehs_protocol::encode(
            &Message::EStop(engaged),
            (i % 16) as u8,
            &bench.recorder.protocol,
        )?;
        let frame = ehs_can::Frame::from_array(encoded.id, encoded.data);
        random_phase(&mut rng);
        let t_req = now_ns();
        bench
            .recorder
            .inject
            .push(frame)
            .map_err(|_| anyhow::anyhow!("injection ring full"))?;
        out.push(bench.measure_and_reset(t_req)?);
    }
    Ok(out)
}

fn main() -> Result<()> {
    let mut trials = 1000;
    let mut json = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--trials" => trials = args.next().context("--trials N")?.parse()?,
            "--json" => json = Some(args.next().context("--json FILE")?),
            // `cargo bench` passes this to every bench binary.
            "--bench" => {}
            other => bail!("unknown argument {other}"),
        }
    }
    if trials == 0 {
        bail!("--trials must be > 0");
    }
    // One path after the other: two real-time loops at once would take the CPUs from
    // the socket thread under test.
    let (socket, client) = socket_path(trials)?;
    let bus = bus_path(trials)?;
    let report = Report {
        schema_version: SCHEMA_VERSION,
        period_us: PERIOD_NS as f64 * 1e-3,
        socket: PathReport::of(&socket),
        socket_client_within_period: client.iter().filter(|l| **l <= PERIOD_NS).count(),
        socket_client_to_valve_us: percentiles(client),
        bus_frame: PathReport::of(&bus),
    };
    let text = serde_json::to_string_pretty(&report)?;
    println!("{text}");
    if let Some(path) = json {
        std::fs::write(&path, text).with_context(|| format!("cannot write {path}"))?;
    }
    Ok(())
}
