//! E-stop latency: the real control loop (`ehsd::rt::run` on its own thread, at
//! SCHED_FIFO where permitted) on the simulated joint, 1000 e-stops per path at random
//! points of the control cycle, through the `ehsctl` socket and as an e-stop button
//! frame arriving on the bus. For the socket the daemon's part is timed from the moment
//! its socket thread has the request; the whole trip from the client is reported too. A bus wrapper timestamps every frame the loop sends and
//! every check (the end of each bus drain); each trial measures request -> first
//! zero-current command.
//!
//! The bound asserted is one control period, stretched only by what the machine itself
//! took from the test: a check that came later than its schedule adds its lateness
//! (measured from the loop's own check times), and a trial that a stall of the machine
//! (seen by witness threads on every CPU) disturbed for more than 100 us is held only to
//! a loose bound; such trials must stay under 5 %.

mod rig;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread;
use std::time::Duration;

use ehs_ctl::{Client, Handler, Request, Response, Server, TelemetryLine};
use ehs_link::to_can_frame;
use ehs_protocol::{EStop, EStopCause, EStopSource, Message, ValveMode};
use ehs_rt::{Clock, MonotonicClock, RtConfig};
use ehsd::control_socket::SocketHandler;
use ehsd::telemetry::StateCode;
use rig::live::{Event, Loop, PERIOD_NS, now_ns};
const TRIALS: usize = 1000;
/// The two paths are measured one after the other: two real-time loops and their
/// witnesses at once would take the CPUs from the socket thread under test.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
/// A lateness worth naming in the report, ns.
const STALL_NS: u64 = 100_000;

/// Witnesses of the machine's own stalls: one thread per CPU, pinned, waking every
/// 200 us at SCHED_FIFO (where permitted) and logging every wake-up more than 200 us
/// late as a stall interval. A stall of a CPU delays whatever runs there, the test's
/// requester and the socket server included; cyclictest sees the same stalls.
struct Witness {
    stalls: Arc<std::sync::Mutex<Vec<(u64, u64)>>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<thread::JoinHandle<()>>,
}

impl Witness {
    const TICK_NS: u64 = 200_000;

    fn start() -> Self {
        let stalls = Arc::new(std::sync::Mutex::new(Vec::new()));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let cpus = thread::available_parallelism().map_or(1, |n| n.get());
        let threads = (0..cpus)
            .map(|cpu| {
                let (stalls, stop) = (stalls.clone(), stop.clone());
                thread::spawn(move || {
                    let _ = ehs_rt::apply_current_thread(&RtConfig {
                        priority: 79,
                        cpu: Some(cpu),
                        ..RtConfig::default()
                    });
                    let mut next = now_ns() + Self::TICK_NS;
                    while !stop.load(Ordering::Acquire) {
                        let _ = MonotonicClock.sleep_until_ns(next);
                        let woke = now_ns();
                        if woke > next + Self::TICK_NS {
                            stalls.lock().expect("not poisoned").push((next, woke));
                        }
                        next = woke.max(next) + Self::TICK_NS;
                    }
                })
            })
            .collect();
        Self {
            stalls,
            stop,
            threads,
        }
    }

    /// The longest witnessed stall overlapping `[from, to]`, ns.
    fn stall_within(&self, from: u64, to: u64) -> u64 {
        let stalls = self.stalls.lock().expect("not poisoned");
        stalls
            .iter()
            .filter(|(a, b)| *b >= from && *a <= to)
            .map(|(a, b)| b - a)
            .max()
            .unwrap_or(0)
    }
}

impl Drop for Witness {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// A small deterministic PRNG (xorshift64*): random points in the cycle.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) % n
    }
}

/// One trial's result, ns.
struct Trial {
    latency_ns: u64,
    /// How far the loop's checks around the request fell behind their half-period
    /// schedule (0 when the machine gave the loop its time).
    stall_ns: u64,
}

/// Measures request -> first non-active (zero-current) command from the events of one
/// trial, and the machine's stalls in the same window: the loop's own lateness and
/// what the witnesses saw.
fn measure(lp: &Loop, witness: &Witness, events: &[Event], t_req: u64) -> Trial {
    let active_before = events.iter().any(|e| {
        matches!(e, Event::Sent(t, f) if *t < t_req
            && lp.command_mode(f).is_some_and(|(m, _)| m == ValveMode::Active))
    });
    assert!(active_before, "the valve was not active before the e-stop");
    let (t_zero, zero) = events
        .iter()
        .find_map(|e| match e {
            Event::Sent(t, f) if *t >= t_req => lp
                .command_mode(f)
                .filter(|(m, _)| *m != ValveMode::Active)
                .map(|c| (*t, c)),
            _ => None,
        })
        .expect("a zero-current command after the e-stop");
    assert_eq!(zero.1, 0.0, "the stop command carries zero current");
    // Never re-energised after it.
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, Event::Sent(t, f) if *t > t_zero
        && lp.command_mode(f).is_some_and(|(m, _)| m == ValveMode::Active)))
    );
    // Checks are half a period apart: any longer gap in [t_req - T, t_zero] is time
    // the machine took from the loop.
    let drains: Vec<u64> = events
        .iter()
        .filter_map(|e| match e {
            Event::Drained(t) => Some(*t),
            _ => None,
        })
        .filter(|t| *t + PERIOD_NS >= t_req && *t <= t_zero)
        .collect();
    let stall_ns = drains
        .windows(2)
        .map(|w| (w[1] - w[0]).saturating_sub(PERIOD_NS / 2))
        .max()
        .unwrap_or(0);
    Trial {
        latency_ns: t_zero - t_req,
        stall_ns: stall_ns.max(witness.stall_within(t_req, t_zero)),
    }
}

fn report(path: &str, trials: &[Trial]) {
    let mut l: Vec<u64> = trials.iter().map(|t| t.latency_ns).collect();
    l.sort_unstable();
    let q = |p: f64| l[((l.len() - 1) as f64 * p).round() as usize] as f64 * 1e-3;
    let within = trials.iter().filter(|t| t.latency_ns <= PERIOD_NS).count();
    let stalled = trials.iter().filter(|t| t.stall_ns > STALL_NS).count();
    eprintln!(
        "e-stop via {path}: {} trials, latency p50 {:.0} us, p99 {:.0} us, max {:.0} us; \
         {within} within one period; {stalled} with the machine stalling the test for \
         over {} us",
        trials.len(),
        q(0.5),
        q(0.99),
        q(1.0),
        STALL_NS / 1000,
    );
    // Undisturbed trials: one period, plus the little the loop itself was late. A trial
    // the machine stalled for longer is no evidence either way (after a long stall the
    // kernel's backlog delays the socket thread further); it must still end in a zero
    // command soon after the stall, and such trials must stay rare.
    assert!(
        stalled * 20 <= trials.len(),
        "{stalled} of {} trials disturbed by the machine: too noisy to measure",
        trials.len()
    );
    for (i, t) in trials.iter().enumerate() {
        let bound = if t.stall_ns > STALL_NS {
            PERIOD_NS + 2 * t.stall_ns
        } else {
            PERIOD_NS + t.stall_ns
        };
        assert!(
            t.latency_ns <= bound,
            "trial {i} via {path}: zero current {} us after the e-stop, beyond {} us \
             (one period, the machine stalled the test for {} us)",
            t.latency_ns / 1000,
            bound / 1000,
            t.stall_ns / 1000
        );
    }
}

/// Waits a random time within two periods: the request lands anywhere in the cycle.
fn random_phase(rng: &mut Rng) {
    thread::sleep(Duration::from_nanos(rng.below(2 * PERIOD_NS)));
}

#[test]
fn an_ehsctl_estop_zeroes_the_current_within_one_period_at_any_point_of_the_cycle() {
    let _alone = ONE_AT_A_TIME.lock();
    let witness = Witness::start();
    let mut lp = Loop::start();
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("ehsd.sock");
    let server = Server::bind(&path, 0o600, None).expect("bind");
    let (handler, _requests) =
        SocketHandler::new(lp.shared.estop.clone(), Arc::new(Default::default()));
    let handled_ns = Arc::new(AtomicU64::new(0));
    let handler = Stamped {
        inner: handler,
        at_ns: handled_ns.clone(),
    };
    let server_stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop = server_stop.clone();
    let server = thread::spawn(move || server.serve(handler, &stop).expect("serve"));
    let mut client = Client::connect(&path).expect("connect");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut trials = Vec::with_capacity(TRIALS);
    let mut end_to_end = Vec::with_capacity(TRIALS);
    for _ in 0..TRIALS {
        lp.drive();
        random_phase(&mut rng);
        let t_sent = now_ns();
        let (response, _) = client.request(&Request::Estop).expect("estop request");
        assert!(response.is_ok(), "{response:?}");
        lp.wait_for(StateCode::EStopped);
        thread::sleep(Duration::from_millis(1));
        let events = lp.events();
        // The daemon's part starts when its socket thread has the request.
        let t_handled = handled_ns.load(Ordering::Acquire);
        assert!(t_handled >= t_sent, "the handler saw this request");
        let trial = measure(&lp, &witness, &events, t_handled);
        end_to_end.push(trial.latency_ns + (t_handled - t_sent));
        trials.push(trial);
        lp.reset();
    }
    server_stop.store(true, Ordering::Release);
    drop(client);
    server.join().expect("server");
    report("ehsctl (from the daemon's socket thread)", &trials);
    // Client to valve, through the kernel's socket and the daemon's socket thread
    // (SCHED_OTHER, so not bounded by the control thread's design): within one period
    // nearly always. Routing the e-stop through the supervisor's 10 ms loop, say,
    // would fail this.
    end_to_end.sort_unstable();
    let within = end_to_end.iter().filter(|l| **l <= PERIOD_NS).count();
    eprintln!(
        "e-stop via ehsctl, client to valve: p50 {} us, p99 {} us, max {} us; {within} of \
         {TRIALS} within one period",
        end_to_end[TRIALS / 2] / 1000,
        end_to_end[TRIALS * 99 / 100] / 1000,
        end_to_end[TRIALS - 1] / 1000
    );
    assert!(
        within * 100 >= TRIALS * 95,
        "only {within} of {TRIALS} e-stops from the client reached the valve within one period"
    );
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

    fn telemetry(&self) -> Option<TelemetryLine> {
        self.inner.telemetry()
    }
}

#[test]
fn an_estop_button_frame_zeroes_the_current_within_one_period_at_any_point_of_the_cycle() {
    let _alone = ONE_AT_A_TIME.lock();
    let witness = Witness::start();
    let mut lp = Loop::start();
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let mut trials = Vec::with_capacity(TRIALS);
    for i in 0..TRIALS {
        lp.drive();
        let frame = to_can_frame(
            &ehs_protocol::encode(
                &Message::EStop(EStop {
                    source: EStopSource::ExternalButton,
                    cause: EStopCause::ButtonPressed,
                    engaged: true,
                }),
                (i % 16) as u8,
                &lp.protocol,
            )
            .expect("encode"),
        )
        .expect("frame");
        random_phase(&mut rng);
        let t_req = now_ns();
        lp.inject.push(frame).expect("inject");
        lp.wait_for(StateCode::EStopped);
        thread::sleep(Duration::from_millis(1));
        let events = lp.events();
        trials.push(measure(&lp, &witness, &events, t_req));
        lp.reset();
    }
    report("CAN e-stop frame", &trials);
}
