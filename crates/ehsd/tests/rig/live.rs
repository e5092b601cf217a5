//! The real control loop (`ehsd::rt::run`) on its own thread, at SCHED_FIFO where
//! permitted, on the simulated joint in lock-step, with a recording bus between them:
//! for tests that need the loop itself rather than the core stepped by hand.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread;
use std::time::{Duration, Instant};

use ehs_can::{BusError, BusState, CanBus, Frame};
use ehs_control::ControllerParams;
use ehs_link::{ControllerLink, frame_view};
use ehs_model::PlantParams;
use ehs_protocol::{Message, ProtocolConfig, ValveMode, decode};
use ehs_rt::{Clock, MonotonicClock, RtConfig, SimulatedClock, sample_channel};
use ehs_safety::{LimitsParams, SafetyParams};
use ehs_trajectory::{Sine, Trajectory};
use ehsd::bus::ControlBus;
use ehsd::core::{Command, Core, CoreConfig, SharedTrajectory};
use ehsd::rt::{Channels, Clocks, Reply, Shared, Update, run};
use ehsd::sim::SimBus;
use ehsd::telemetry::{CycleRecord, StateCode};
use rtrb::{Consumer, Producer, RingBuffer};

pub const PERIOD_S: f64 = 1e-3;
pub const PERIOD_NS: u64 = 1_000_000;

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

/// The controller's end of the simulated joint's bus, plus an injection queue (frames
/// that "arrive" at the controller, e.g. from an e-stop button node) and an event log.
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

impl ControlBus for RecordingBus {
    fn true_angle_rad(&self) -> Option<f64> {
        self.inner.true_angle_rad()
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
    pub commands: Producer<(u64, Command)>,
    pub inject: Producer<Frame>,
    pub events: Consumer<Event>,
    pub protocol: ProtocolConfig,
    pub updates: Producer<Update>,
    pub retired: Consumer<Update>,
    pub replies: Consumer<Reply>,
    pub telemetry: Consumer<CycleRecord>,
    thread: Option<thread::JoinHandle<ThreadCounts>>,
    _samples: ehs_rt::SampleRecorder,
    seq: u64,
}

impl Loop {
    /// Starts the loop and waits until sensor frames flow.
    pub fn start() -> Self {
        let plant = PlantParams {
            dead_time_s: 0.1,
            ..PlantParams::default()
        };
        let protocol = ProtocolConfig::new(plant.rated_current);
        let clock = SimulatedClock::new(0);
        let joint = SimBus::new(&plant, &protocol, PERIOD_S, 0.0, clock.clone()).expect("joint");
        let (inject, inject_rx) = RingBuffer::new(16);
        let (events_tx, events) = RingBuffer::new(1 << 16);
        let bus = RecordingBus {
            inner: joint,
            inject: inject_rx,
            events: events_tx,
        };
        let link = ControllerLink::new(bus, &protocol).expect("protocol");
        let shared = Arc::new(Shared::default());
        let sine: Arc<dyn Trajectory> =
            // Gentle: a thousand category-0 stops in motion must not leave load
            // pressure (torque) beyond the limits for the next start.
            Arc::new(Sine::new(0.0, 2f64.to_radians(), 0.5).expect("sine"));
        let core = Core::new(
            link,
            CoreConfig {
                period_s: PERIOD_S,
                plant: plant.clone(),
                controller: ControllerParams::default(),
                limits: LimitsParams::default().si(),
                // Few frames to arm: the trials measure the e-stop, not the arming.
                safety: SafetyParams {
                    arm_valid_frames: 5,
                    ..SafetyParams::default()
                },
                blend_s: 0.2,
            },
            SharedTrajectory(sine),
            // Deadline faults off: a VM stall must not end a trial before its e-stop.
            u32::MAX,
            shared.estop.clone(),
        );
        let (commands, commands_rx) = RingBuffer::new(16);
        let (replies_tx, replies) = RingBuffer::new(16);
        let (updates, updates_rx) = RingBuffer::new(4);
        let (retired_tx, retired) = RingBuffer::new(4);
        let (telemetry_tx, telemetry) = RingBuffer::new(16);
        let (sink, samples) = sample_channel(16).expect("sample channel");
        let channels = Channels {
            commands: commands_rx,
            replies: replies_tx,
            updates: updates_rx,
            retired: retired_tx,
            telemetry: telemetry_tx,
            samples: sink,
        };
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
                let clocks = Clocks {
                    wall: MonotonicClock,
                    control: clock,
                };
                let out = run(core, clocks, &rt, channels, &thread_shared);
                let counts = ThreadCounts {
                    allocations: ehs_alloc_count::allocations() - a0,
                    deallocations: ehs_alloc_count::deallocations() - d0,
                };
                out.expect("control loop");
                counts
            })
            .expect("spawn");
        // Arm only once sensor frames flow (as the daemon waits for them).
        while shared.heartbeat.load(Ordering::Acquire) < 10 {
            thread::sleep(Duration::from_millis(1));
        }
        Self {
            shared,
            commands,
            inject,
            events,
            protocol,
            updates,
            retired,
            replies,
            telemetry,
            thread: Some(thread),
            _samples: samples,
            seq: 0,
        }
    }

    /// The state of the last period.
    pub fn state(&self) -> StateCode {
        StateCode::from_raw(self.shared.state.load(Ordering::Acquire))
    }

    /// Waits (5 s at most) for a state.
    pub fn wait_for(&self, want: StateCode) {
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.state() != want {
            assert!(
                Instant::now() < deadline,
                "state {:?} (fault E{}) instead of {want:?}",
                self.state(),
                self.shared.fault_code.load(Ordering::Acquire)
            );
            thread::sleep(Duration::from_micros(200));
        }
    }

    /// Sends an operator command.
    pub fn command(&mut self, c: Command) {
        self.seq += 1;
        self.commands.push((self.seq, c)).expect("command ring");
    }

    /// Arms, starts and lets the loop drive the valve for a few periods. Clears the
    /// event log first.
    pub fn drive(&mut self) {
        self.events();
        self.command(Command::Arm);
        self.wait_for(StateCode::Armed);
        self.command(Command::Start);
        self.wait_for(StateCode::Running);
        thread::sleep(Duration::from_millis(3));
    }

    /// Resets and waits for disabled.
    pub fn reset(&mut self) {
        self.command(Command::Reset);
        self.wait_for(StateCode::Disabled);
    }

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
        match decode(frame_view(f), &self.protocol) {
            Ok((Message::ValveCommand(c), _)) => Some((c.mode, c.current_a)),
            _ => None,
        }
    }
}

impl Loop {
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
