//! The real control loop (`ehs_loop::rt::run`) on the test's own thread, on simulated time.
//!
//! The wall clock is a [`Script`]: simulated time whose sleeps advance it at once and, on
//! the way, perform the test's actions at their instants (operator commands, the
//! operator's e-stop flag, frames arriving on the bus, a stall, the end of the run). The
//! control clock is the same time (or, to see the lock-step of the sim backend, a
//! separate simulated clock). The simulated joint is behind the bus; a [`TestBus`] around
//! it logs what the controller sends, at its control time. Nothing depends on the
//! machine: every run is the same.

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use ehs_can::{BusError, BusState, CanBus, Frame};
use ehs_loop::core::Command;
use ehs_loop::joints::Joints;
use ehs_loop::rt::{Clocks, Reply, Shared, Update, run};
use ehs_loop::telemetry::{CycleRecord, StateCode};
use ehs_node::sim::{SimBus, SimJoint};
use ehs_protocol::{Message, ProtocolConfig, ValveMode, decode};
use ehs_rt::{Clock, CycleCounters, RtConfig, SampleRecorder, SimulatedClock};
use nix::errno::Errno;
use rtrb::{Consumer, Producer, RingBuffer};

use ehs_loop::rt::Ends;

use super::setup::{self, PERIOD_NS};

/// Something the test does at an instant of the wall clock.
#[derive(Clone, Copy, Debug)]
pub enum Action {
    /// An operator command through the command ring.
    Command(Command),
    /// The operator's e-stop flag, as the socket thread sets it for `ehsctl estop`.
    EStopFlag,
    /// A frame arrives at the controller (e.g. from an e-stop button node).
    Arrive(Frame),
    /// The machine stalls the control thread this long (the wall clock jumps).
    Stall(u64),
    /// Ends the loop (it leaves at its next period).
    Stop,
}

/// Decides what to do next from the time and the state the loop last published; asked
/// at every sleep of the loop. Returns an action and when to do it (not before now).
pub type Driver = Box<dyn FnMut(u64, StateCode) -> Option<(u64, Action)>>;

/// The wall clock of a stepped run and the test's actions on it.
pub struct Script {
    time: SimulatedClock,
    /// Due actions in the order they are performed.
    actions: RefCell<VecDeque<(u64, Action)>>,
    driver: RefCell<Option<Driver>>,
    commands: RefCell<Producer<(u64, Command)>>,
    arrivals: RefCell<Producer<Frame>>,
    telemetry: RefCell<Consumer<CycleRecord>>,
    /// The loop's telemetry, drained at every sleep.
    records: RefCell<Vec<CycleRecord>>,
    shared: Arc<Shared>,
    seq: Cell<u64>,
}

impl Script {
    /// Inserts `action` at `t_ns`, after those already at that instant.
    fn schedule(actions: &mut VecDeque<(u64, Action)>, t_ns: u64, action: Action) {
        let i = actions.partition_point(|a| a.0 <= t_ns);
        actions.insert(i, (t_ns, action));
    }

    /// Moves the loop's telemetry into `records`.
    fn drain(&self) {
        let mut telemetry = self.telemetry.borrow_mut();
        let mut records = self.records.borrow_mut();
        while let Ok(r) = telemetry.pop() {
            records.push(r);
        }
    }

    /// Takes the loop's telemetry, then asks the driver, if any, what to do next.
    fn consult(&self) {
        self.drain();
        let mut driver = self.driver.borrow_mut();
        let Some(driver) = driver.as_mut() else {
            return;
        };
        let state = StateCode::from_code(self.shared.state.load(Ordering::Acquire));
        let now_ns = self.time.ns();
        if let Some((t_ns, action)) = driver(now_ns, state) {
            Self::schedule(&mut self.actions.borrow_mut(), t_ns.max(now_ns), action);
        }
    }

    fn perform(&self, action: Action) {
        match action {
            Action::Command(c) => {
                self.seq.set(self.seq.get() + 1);
                let pushed = self.commands.borrow_mut().push((self.seq.get(), c));
                pushed.expect("command ring");
            }
            Action::EStopFlag => self.shared.estop.store(true, Ordering::Release),
            Action::Arrive(f) => self.arrivals.borrow_mut().push(f).expect("arrivals"),
            Action::Stall(ns) => self.time.advance_ns(ns),
            Action::Stop => self.shared.stop.store(true, Ordering::Release),
        }
    }
}

impl Clock for &Script {
    fn now_ns(&self) -> Result<u64, Errno> {
        self.time.now_ns()
    }

    /// Takes the telemetry, asks the driver, performs the actions due up to
    /// `deadline_ns`, each at its instant, then moves the time to the deadline.
    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        self.consult();
        loop {
            let due = {
                let mut actions = self.actions.borrow_mut();
                match actions.front() {
                    Some(&(at, _)) if at <= deadline_ns => actions.pop_front(),
                    _ => None,
                }
            };
            let Some((at, action)) = due else { break };
            self.time.sleep_until_ns(at)?;
            self.perform(action);
        }
        self.time.sleep_until_ns(deadline_ns)
    }
}

/// The simulated joint's bus, plus frames arriving from elsewhere and a log of every
/// frame the controller sent with its control time.
pub struct TestBus {
    inner: SimBus,
    clock: SimulatedClock,
    arrivals: Consumer<Frame>,
    sent: Vec<(u64, Frame)>,
}

impl CanBus for TestBus {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        match self.arrivals.pop() {
            Ok(f) => Ok(Some(f)),
            Err(_) => self.inner.try_recv(),
        }
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)?;
        self.sent.push((self.clock.ns(), *frame));
        Ok(())
    }

    fn state(&self) -> BusState {
        self.inner.state()
    }
}

/// The ends of the rings a stepped loop's test keeps open but does not use.
type OtherEnds = (
    Consumer<Reply>,
    Producer<Box<Update>>,
    Consumer<Box<Update>>,
    SampleRecorder,
);

/// A loop to run on simulated time, and the actions to run it with.
pub struct Stepped {
    script: Script,
    control: SimulatedClock,
    core: ehs_loop::core::Core<TestBus>,
    channels: ehs_loop::rt::Channels,
    /// The test's other ends, kept open.
    _ends: OtherEnds,
    protocol: ProtocolConfig,
}

/// One valve command the controller sent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sent {
    /// Control time, ns.
    pub t_ns: u64,
    pub mode: ValveMode,
    pub current_a: f64,
}

/// What a stepped run did.
pub struct Outcome {
    /// Every valve command, in order.
    pub commands: Vec<Sent>,
    /// One record per period.
    pub records: Vec<CycleRecord>,
    pub counters: CycleCounters,
}

impl Stepped {
    /// The loop on the simulated joint, the wall and the control clock one time.
    pub fn new() -> Self {
        Self::build(false)
    }

    /// The same with the control clock separate from the wall clock, as the daemon's
    /// sim backend runs (its wall clock is the monotonic clock).
    pub fn lock_step() -> Self {
        Self::build(true)
    }

    fn build(separate: bool) -> Self {
        let plant = setup::plant();
        Self::on(
            &SimJoint::new(&plant),
            setup::core_config(&plant),
            setup::gentle_sine(),
            separate,
        )
    }

    /// The loop over `joint`, its core with `cfg` and `trajectory`; the wall clock is the
    /// control clock unless `separate`.
    pub fn on(
        joint: &SimJoint,
        cfg: ehs_loop::core::CoreConfig,
        trajectory: ehs_loop::core::SharedTrajectory,
        separate: bool,
    ) -> Self {
        let protocol = setup::protocol(&cfg.plant);
        let (joint, control) = setup::sim_joint(joint, &protocol);
        let truth = joint.truth();
        let time = if separate {
            SimulatedClock::new(0)
        } else {
            control.clone()
        };
        let (arrive, arrivals) = RingBuffer::new(16);
        let bus = TestBus {
            inner: joint,
            clock: control.clone(),
            arrivals,
            sent: Vec::new(),
        };
        let shared = Arc::new(Shared::default());
        let mut core = setup::core_with(bus, cfg, trajectory, shared.estop.clone());
        core.set_truth(truth);
        let (channels, ends) = setup::rings(16);
        let Ends {
            commands,
            replies,
            updates,
            retired,
            telemetry,
            samples,
        } = ends;
        let script = Script {
            time,
            actions: RefCell::new(VecDeque::new()),
            driver: RefCell::new(None),
            commands: RefCell::new(commands),
            arrivals: RefCell::new(arrive),
            telemetry: RefCell::new(telemetry),
            records: RefCell::new(Vec::new()),
            shared,
            seq: Cell::new(0),
        };
        Self {
            script,
            control,
            core,
            channels,
            _ends: (replies, updates, retired, samples),
            protocol,
        }
    }

    /// Does `action` at `t_ns` on the wall clock.
    pub fn at(&mut self, t_ns: u64, action: Action) -> &mut Self {
        Script::schedule(self.script.actions.get_mut(), t_ns, action);
        self
    }

    /// Lets `driver` decide the actions as the run goes.
    pub fn drive(&mut self, driver: impl FnMut(u64, StateCode) -> Option<(u64, Action)> + 'static) {
        *self.script.driver.get_mut() = Some(Box::new(driver));
    }

    /// Arms at `t_ns`, starts 10 periods later.
    pub fn arm_and_start_at(&mut self, t_ns: u64) -> &mut Self {
        self.at(t_ns, Action::Command(Command::Arm))
            .at(t_ns + 10 * PERIOD_NS, Action::Command(Command::Start))
    }

    /// Runs the loop on this thread until the [`Action::Stop`].
    pub fn run(self) -> Outcome {
        let rt = RtConfig {
            max_consecutive_overruns: u32::MAX,
            ..RtConfig::default()
        };
        let clocks = Clocks {
            wall: &self.script,
            control: self.control.clone(),
        };
        let shared = self.script.shared.clone();
        let exit = run(Joints::from(self.core), clocks, &rt, self.channels, &shared).expect("loop");
        self.script.drain();
        let records = self.script.records.take();
        let commands = exit
            .joints
            .first()
            .link()
            .bus()
            .sent
            .iter()
            .filter_map(|(t_ns, f)| match decode(f, &self.protocol) {
                Ok((Message::ValveCommand(c), _)) => Some(Sent {
                    t_ns: *t_ns,
                    mode: c.mode,
                    current_a: c.current_a,
                }),
                _ => None,
            })
            .collect();
        Outcome {
            commands,
            records,
            counters: exit.counters,
        }
    }
}
