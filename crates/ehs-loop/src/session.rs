//! A timed run of the real loop ([`rt::run`](crate::rt::run)) with its supervisor on the
//! loop's own thread, for what closes a loop around a joint without the daemon: the
//! simulated node's closed-loop mode (`ehs-node --bus memory`) and the vcan tests.
//!
//! The supervisor does what the daemon's does for `ehsd --duration`, through the same
//! rings: it arms once the sensor frames are fresh, starts once armed, and ends the loop
//! after the planned time, at a fault or e-stop, or when asked. It runs inside the loop's
//! wall-clock sleeps (the session is its wall clock), after the period's work, so it
//! acts at the same cycles on every run: on simulated time the whole run is
//! deterministic. It only pops and pushes the rings: no allocation, no lock.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};

use ehs_can::CanBus;
use ehs_rt::{Clock, RtConfig};
use nix::errno::Errno;

use crate::core::{Command, CoreRefusal};
use crate::joints::Joints;
use crate::rt::{self, Clocks, Ends, Exit, Shared};
use crate::telemetry::{CycleRecord, StateCode};

/// Sensor frames count as flowing (arming may begin) once the newest is this young, s
/// (as the daemon waits for them).
const SENSOR_FRESH_S: f64 = 0.01;
/// Commands (and replies) in flight: the supervisor sends two.
const COMMAND_RING: usize = 4;
/// Telemetry records in flight: drained twice a period.
const TELEMETRY_RING: usize = 64;

/// How a session ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ending {
    /// It ran for the planned time and was still under control at its end.
    Completed,
    /// The stop flag was set (a signal).
    Stopped,
    /// The joint faulted or was e-stopped: the first record in that state.
    Tripped(CycleRecord),
    /// The core refused a command (say, a start outside the soft band).
    Refused(Command, CoreRefusal),
    /// The planned time passed before the joint was running (no sensor frames, or the
    /// arming never completed): the last record.
    NeverRan(CycleRecord),
}

/// What the supervisor is waiting for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Fresh sensor frames, to arm.
    Sensor,
    /// `Armed`, to start.
    Armed,
    /// `Running`, after the start.
    Started,
    /// The end of the planned time.
    Running,
    /// Nothing: the loop leaves at its next period.
    Done,
}

/// The supervisor's state, borrowed at each of the loop's sleeps.
struct Supervisor<'a, F> {
    ends: Ends,
    shared: &'a Shared,
    stop: &'a AtomicBool,
    cycles: u64,
    phase: Phase,
    seq: u64,
    ending: Option<Ending>,
    started_s: Option<f64>,
    on_record: F,
}

/// The wall clock of a session: `wall`, with the supervisor run at each sleep.
struct Session<'a, W, F> {
    wall: W,
    supervisor: RefCell<Supervisor<'a, F>>,
}

/// How a session ended, and what the loop owned.
pub struct Outcome<B: CanBus> {
    /// Why it ended.
    pub ending: Ending,
    /// Loop time of the first period running under control (after the start), s.
    pub started_s: Option<f64>,
    /// The loop's counters, core and rings (freed by the caller).
    pub exit: Exit<B>,
}

impl<F: FnMut(&CycleRecord)> Supervisor<'_, F> {
    /// Takes the loop's new records and replies and acts on them.
    fn consult(&mut self) {
        while let Ok(reply) = self.ends.replies.pop() {
            if let Err(refusal) = reply.result {
                self.end(Ending::Refused(reply.command, refusal));
            }
        }
        while let Ok(r) = self.ends.telemetry.pop() {
            (self.on_record)(&r);
            self.take(&r);
        }
        if self.stop.load(Ordering::Acquire) {
            self.end(Ending::Stopped);
        }
    }

    /// One record: the next command when its time has come, the end when it is due.
    fn take(&mut self, r: &CycleRecord) {
        let tripped = matches!(r.state, StateCode::Faulted | StateCode::EStopped);
        let last = r.cycle >= self.cycles;
        match self.phase {
            Phase::Done => {}
            _ if tripped => self.end(Ending::Tripped(*r)),
            Phase::Running if last => self.end(Ending::Completed),
            Phase::Running if !r.state.drives_valve() => self.end(Ending::Tripped(*r)),
            _ if last => self.end(Ending::NeverRan(*r)),
            Phase::Sensor if r.theta_meas_rad.is_finite() && r.sensor_age_s < SENSOR_FRESH_S => {
                self.command(Command::Arm, Phase::Armed);
            }
            Phase::Armed if r.state == StateCode::Armed => {
                self.command(Command::Start, Phase::Started);
            }
            Phase::Started if r.state == StateCode::Running => {
                self.started_s = Some(r.t_s);
                self.phase = Phase::Running;
            }
            _ => {}
        }
    }

    fn command(&mut self, command: Command, next: Phase) {
        self.seq += 1;
        // The ring has room: the supervisor sends one command per phase.
        let _ = self.ends.commands.push((self.seq, command));
        self.phase = next;
    }

    fn end(&mut self, ending: Ending) {
        if self.ending.is_none() {
            self.ending = Some(ending);
            self.phase = Phase::Done;
            self.shared.stop.store(true, Ordering::Release);
        }
    }
}

impl<W: Clock, F: FnMut(&CycleRecord)> Clock for &Session<'_, W, F> {
    fn now_ns(&self) -> Result<u64, Errno> {
        self.wall.now_ns()
    }

    /// Runs the supervisor, then sleeps on the wall clock.
    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        self.supervisor.borrow_mut().consult();
        self.wall.sleep_until_ns(deadline_ns)
    }
}

/// Runs `joints` (one core, or several) on `clocks` (as [`rt::run`]) for `duration_s` of loop time, arming and
/// starting it on the way; every period's record goes to `on_record` (on the loop's
/// thread: it must not allocate). Ends early at a trip, a refused command, or when `stop`
/// is set. The loop's last period is the one whose record ends the session.
pub fn run<B, W, C>(
    joints: impl Into<Joints<B>>,
    clocks: Clocks<W, C>,
    rt: &RtConfig,
    duration_s: f64,
    stop: &AtomicBool,
    on_record: impl FnMut(&CycleRecord),
) -> Result<Outcome<B>, Errno>
where
    B: CanBus,
    W: Clock,
    C: Clock,
{
    let joints = joints.into();
    let (channels, ends) = rt::rings(COMMAND_RING, 1, TELEMETRY_RING).map_err(|_| Errno::EINVAL)?;
    let shared = Shared::default();
    let period_s = rt.period_ns() as f64 * 1e-9;
    let session = Session {
        wall: clocks.wall,
        supervisor: RefCell::new(Supervisor {
            ends,
            shared: &shared,
            stop,
            cycles: (duration_s / period_s).round().max(1.0) as u64,
            phase: Phase::Sensor,
            seq: 0,
            ending: None,
            started_s: None,
            on_record,
        }),
    };
    let looped = Clocks {
        wall: &session,
        control: clocks.control,
    };
    let exit = rt::run(joints, looped, rt, channels, &shared)?;
    let mut supervisor = session.supervisor.into_inner();
    // The records of the last period, published after the last sleep.
    supervisor.consult();
    Ok(Outcome {
        ending: supervisor.ending.unwrap_or(Ending::Stopped),
        started_s: supervisor.started_s,
        exit,
    })
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use ehs_can::MemoryBus;
    use ehs_control::ControllerParams;
    use ehs_link::ControllerLink;
    use ehs_model::PlantParams;
    use ehs_protocol::ProtocolConfig;
    use ehs_rt::SimulatedClock;
    use ehs_safety::{LimitsParams, SafetyParams};
    use ehs_trajectory::{Sine, Trajectory};

    use super::*;
    use crate::core::Core;
    use crate::core::{CoreConfig, SharedTrajectory};

    /// A session over a bus with nobody on the other end, on simulated time.
    fn silent(duration_s: f64, stop: &AtomicBool) -> (Ending, u64, u64) {
        let plant = PlantParams::default();
        let (bus, _far_end) = MemoryBus::pair(64);
        let link =
            ControllerLink::new(bus, &ProtocolConfig::new(plant.rated_current)).expect("protocol");
        let sine: Arc<dyn Trajectory> = Arc::new(Sine::new(0.0, 0.1, 1.0).expect("sine"));
        let cfg = CoreConfig {
            period_s: 1e-3,
            plant,
            controller: ControllerParams::default(),
            limits: LimitsParams::default().si(),
            safety: SafetyParams::default(),
            blend_s: 0.5,
            mounting: ehs_model::Mounting::IDENTITY,
        };
        let core = Core::new(link, cfg, SharedTrajectory(sine), 2, Arc::default());
        let clock = SimulatedClock::new(0);
        let clocks = Clocks {
            wall: clock.clone(),
            control: clock,
        };
        let mut records = 0;
        let outcome = run(core, clocks, &RtConfig::default(), duration_s, stop, |_| {
            records += 1;
        })
        .expect("simulated time");
        (outcome.ending, outcome.exit.counters.cycles, records)
    }

    #[test]
    fn without_sensor_frames_it_never_arms_and_ends_after_the_planned_periods() {
        let (ending, cycles, records) = silent(0.25, &AtomicBool::new(false));
        match ending {
            Ending::NeverRan(r) => {
                assert_eq!((r.cycle, r.state), (250, StateCode::Disabled));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!((cycles, records), (250, 250), "the last period ends it");
    }

    #[test]
    fn the_stop_flag_ends_it_at_once() {
        let (ending, cycles, _) = silent(10.0, &AtomicBool::new(true));
        assert_eq!(ending, Ending::Stopped);
        assert!(cycles <= 2, "{cycles} periods");
    }
}
