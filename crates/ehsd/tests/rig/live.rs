//! The real control loop (`ehs_loop::rt::run`) on its own thread, at SCHED_FIFO where
//! permitted, paced by a real wall clock, with the simulated joint behind the bus in
//! lock-step on simulated time: for the no-allocation proof of the control thread and
//! for the e-stop latency benchmark. Nothing here asserts how fast anything happens; the
//! waits for a state are generous.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread;
use std::time::{Duration, Instant};

use ehs_can::{BusError, BusState, CanBus, Frame};
use ehs_loop::core::{Command, Core};
use ehs_loop::joints::Joints;
use ehs_loop::rt::{Clocks, Shared, Update, run};
use ehs_loop::telemetry::StateCode;
use ehs_node::sim::SimBus;
use ehs_protocol::{Message, ProtocolConfig, ValveMode, decode};
use ehs_rt::{Clock, MonotonicClock, RtConfig};
use rtrb::{Consumer, Producer, RingBuffer};

use ehs_loop::rt::Ends;

use super::setup;

/// How long a wait for a state may take before the test gives up: long enough for a
/// machine busy with other work.
const STATE_WAIT: Duration = Duration::from_secs(30);

/// Monotonic time, ns.
pub fn now_ns() -> u64 {
    MonotonicClock.now_ns().expect("CLOCK_MONOTONIC")
}

/// What the loop did on the bus, with monotonic timestamps.
#[derive(Clone, Copy, Debug)]
pub enum Event {
    /// A bus drain ended (the loop polled the bus: one per check).
    Drained(u64),
    /// A frame went out.
    Sent(u64, Frame),
}

/// The simulated joint's bus, plus an injection queue (frames that "arrive" at the
/// controller, e.g. from an e-stop button node) and an event log.
pub struct RecordingBus {
    inner: SimBus,
    inject: Consumer<Frame>,
    events: Producer<Event>,
}

impl CanBus for RecordingBus {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        if let Ok(f) = self.inject.pop() {
            return Ok(Some(f));
        }
        let r = self.inner.try_recv()?;
        if r.is_none() {
            let _ = self.events.push(Event::Drained(now_ns()));
        }
        Ok(r)
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)?;
        let _ = self.events.push(Event::Sent(now_ns(), *frame));
        Ok(())
    }

    fn state(&self) -> BusState {
        self.inner.state()
    }
}

/// The test's ends of a [`RecordingBus`].
pub struct Recorder {
    pub inject: Producer<Frame>,
    events: Consumer<Event>,
    pub protocol: ProtocolConfig,
}

impl Recorder {
    /// The events logged since the last call.
    pub fn events(&mut self) -> Vec<Event> {
        let mut v = Vec::new();
        while let Ok(e) = self.events.pop() {
            v.push(e);
        }
        v
    }

    /// The valve command a frame carries, if it is one.
    pub fn command_mode(&self, f: &Frame) -> Option<(ValveMode, f64)> {
        match decode(f, &self.protocol) {
            Ok((Message::ValveCommand(c), _)) => Some((c.mode, c.current_a)),
            _ => None,
        }
    }
}

/// What the control thread did: allocations and frees it made inside `run`.
#[derive(Clone, Copy, Debug, Default)]
pub struct ThreadCounts {
    pub allocations: u64,
    pub deallocations: u64,
}

/// The loop and the test's ends of its rings.
pub struct Loop {
    pub shared: Arc<Shared>,
    pub ends: Ends,
    thread: Option<thread::JoinHandle<ThreadCounts>>,
    seq: u64,
}

impl Loop {
    /// The loop as the daemon runs its sim backend: its own types, the core over the
    /// simulated joint's bus (`SimBus`) acting on simulated time, paced by the monotonic
    /// clock.
    pub fn daemon_sim() -> Self {
        let plant = setup::plant();
        let (joint, clock) = setup::joint(&plant);
        let truth = joint.truth();
        let shared = Arc::new(Shared::default());
        let mut core = setup::core(joint, &plant, shared.estop.clone());
        core.set_truth(truth);
        let clocks = Clocks {
            wall: MonotonicClock,
            control: clock,
        };
        Self::spawn(Joints::from(core), clocks, shared)
    }

    /// As [`daemon_sim`](Self::daemon_sim) with `n` joints (node ids 1 to `n`), each its
    /// own simulated joint on its own bus, all on one simulated clock.
    pub fn daemon_sim_joints(n: u8) -> Self {
        let plant = setup::plant();
        let clock = ehs_rt::SimulatedClock::new(0);
        let shared = Arc::new(Shared::default());
        let cores = (1..=n)
            .map(|id| {
                let protocol = setup::protocol(&plant).for_node(id).expect("node id");
                let joint = ehs_node::sim::SimJoint::new(&plant);
                let bus =
                    SimBus::new(&joint, &protocol, setup::PERIOD_S, clock.clone()).expect("joint");
                let truth = bus.truth();
                let link = ehs_link::ControllerLink::new(bus, &protocol).expect("protocol");
                let mut core = Core::new(
                    link,
                    setup::core_config(&plant),
                    setup::gentle_sine(),
                    u32::MAX,
                    shared.estop.clone(),
                );
                core.set_truth(truth);
                core
            })
            .collect();
        let clocks = Clocks {
            wall: MonotonicClock,
            control: clock,
        };
        Self::spawn(Joints::new(cores).expect("1 to 4 joints"), clocks, shared)
    }

    /// The loop over a generic bus, a [`RecordingBus`] around the simulated joint, paced
    /// by `wall`.
    pub fn recording<W: Clock + Send + 'static>(wall: W) -> (Self, Recorder) {
        let plant = setup::plant();
        let (joint, clock) = setup::joint(&plant);
        let truth = joint.truth();
        let (inject, inject_rx) = RingBuffer::new(16);
        let (events_tx, events) = RingBuffer::new(1 << 16);
        let bus = RecordingBus {
            inner: joint,
            inject: inject_rx,
            events: events_tx,
        };
        let shared = Arc::new(Shared::default());
        let mut core = setup::core(bus, &plant, shared.estop.clone());
        core.set_truth(truth);
        let clocks = Clocks {
            wall,
            control: clock,
        };
        let recorder = Recorder {
            inject,
            events,
            protocol: setup::protocol(&plant),
        };
        (Self::spawn(Joints::from(core), clocks, shared), recorder)
    }

    /// Starts `rt::run` on its own thread and waits until sensor frames flow.
    fn spawn<B, W, C>(joints: Joints<B>, clocks: Clocks<W, C>, shared: Arc<Shared>) -> Self
    where
        B: CanBus + Send + 'static,
        W: Clock + Send + 'static,
        C: Clock + Send + 'static,
    {
        let (channels, ends) = setup::rings(16);
        let thread_shared = shared.clone();
        let thread = thread::Builder::new()
            .name("test-rt".into())
            .spawn(move || {
                // SCHED_FIFO and mlockall where permitted; the test runs either way.
                let rt = RtConfig {
                    max_consecutive_overruns: u32::MAX,
                    ..RtConfig::default()
                };
                let _report = ehs_rt::apply_current_thread(&rt);
                let (a0, d0) = (
                    ehs_alloc_count::allocations(),
                    ehs_alloc_count::deallocations(),
                );
                let out = run(joints, clocks, &rt, channels, &thread_shared);
                let counts = ThreadCounts {
                    allocations: ehs_alloc_count::allocations() - a0,
                    deallocations: ehs_alloc_count::deallocations() - d0,
                };
                // Freed here, after the count: what the loop owned.
                drop(out.expect("control loop"));
                counts
            })
            .expect("spawn");
        let lp = Self {
            shared,
            ends,
            thread: Some(thread),
            seq: 0,
        };
        // Arm only once sensor frames flow (as the daemon waits for them).
        lp.wait_until(
            |lp| lp.shared.heartbeat.load(Ordering::Acquire) >= 10,
            "sensor frames",
        );
        lp
    }

    fn wait_until(&self, done: impl Fn(&Self) -> bool, what: &str) {
        let deadline = Instant::now() + STATE_WAIT;
        while !done(self) {
            assert!(
                Instant::now() < deadline,
                "no {what}: state {:?} (fault E{})",
                self.state(),
                self.shared.fault_code.load(Ordering::Acquire)
            );
            thread::sleep(Duration::from_micros(200));
        }
    }

    /// The state of the last period.
    pub fn state(&self) -> StateCode {
        StateCode::from_code(self.shared.state.load(Ordering::Acquire))
    }

    /// Waits for a state.
    pub fn wait_for(&self, want: StateCode) {
        self.wait_until(|lp| lp.state() == want, want.name());
    }

    /// Sends an operator command.
    pub fn command(&mut self, c: Command) {
        self.seq += 1;
        self.ends
            .commands
            .push((self.seq, c))
            .expect("command ring");
    }

    /// Sends `update` and waits until the loop hands back what it replaced.
    pub fn exchange(&mut self, update: Update) -> Box<Update> {
        self.ends
            .updates
            .push(Box::new(update))
            .expect("update ring");
        let deadline = Instant::now() + STATE_WAIT;
        loop {
            if let Ok(old) = self.ends.retired.pop() {
                return old;
            }
            assert!(Instant::now() < deadline, "no update came back");
            thread::sleep(Duration::from_millis(1));
        }
    }

    /// Arms, starts and lets the loop drive the valve for a few periods.
    pub fn drive(&mut self) {
        self.command(Command::Arm);
        self.wait_for(StateCode::Armed);
        self.command(Command::Start);
        self.wait_for(StateCode::Running);
        let running = self.shared.heartbeat.load(Ordering::Acquire);
        self.wait_until(
            |lp| lp.shared.heartbeat.load(Ordering::Acquire) >= running + 3,
            "periods running",
        );
    }

    /// Resets and waits for disabled.
    pub fn reset(&mut self) {
        self.command(Command::Reset);
        self.wait_for(StateCode::Disabled);
    }

    /// Stops the loop; what its thread allocated and freed inside `run`.
    pub fn finish(mut self) -> ThreadCounts {
        self.shared.stop.store(true, Ordering::Release);
        let t = self.thread.take().expect("running");
        t.join().expect("control thread")
    }
}

impl Drop for Loop {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
