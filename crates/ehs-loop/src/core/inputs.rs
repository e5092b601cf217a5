//! Phase 3, the input checks: sensor frame plausibility, timeout, corrupt streak, bus
//! state, e-stop frame, joint heartbeat and status, missed deadlines; and the
//! measurement the law acts on.

use std::time::Duration;

use ehs_can::BusState;
use ehs_can::CanBus;
use ehs_control::Measurement;
use ehs_protocol::{NodeState, SensorFrame};
use ehs_safety::{Fault, FaultKind, State};

use super::inbox::Inbox;
use super::{Core, Timing};

/// What the input checks keep between periods.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct SensorState {
    /// The newest valid sensor frame: the measurement until a newer one comes, and the
    /// angle the next frame's jump is checked against.
    pub(super) frame: Option<SensorFrame>,
    /// The start of the period that took it (control time).
    pub(super) at: Option<Duration>,
    /// Rejected frames since the last usable one, over periods without one.
    corrupt_streak: u32,
}

/// What phase 3 found: the period's measurement and the first fault of its checks.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Inputs {
    /// The newest valid frame's angle (NaN before the first) and load pressure, and the
    /// current last commanded.
    pub(super) y: Measurement,
    /// Age of the newest valid sensor frame (none yet: `None`).
    pub(super) sensor_age: Option<Duration>,
    /// The first fault the checks found.
    pub(super) fault: Option<Fault>,
}

/// The sensor frame's check: whether it counts towards arming, and its fault.
struct SensorCheck {
    valid: bool,
    fault: Option<Fault>,
}

impl<B: CanBus> Core<B> {
    /// Checks this period's inputs in their order, keeping the first fault found, and
    /// tells the safety machine whether the sensor frame counts as valid. An engaged
    /// e-stop frame latches at once (category 0), whatever else was found.
    pub(super) fn check_inputs(&mut self, inbox: &Inbox, timing: &Timing) -> Inputs {
        let now = timing.now;
        // Reads the state before an e-stop frame of this period latches.
        let sensor = self.check_sensor(inbox, now);
        let sensor_age = self.sensor.at.map(|at| now.saturating_sub(at));
        if inbox.estop_engaged {
            self.estop(FaultKind::EStopBus);
        }
        // Each later check is asked only if the earlier found nothing (they only read).
        let fault = sensor
            .fault
            .or_else(|| self.sensor_timeout(sensor_age))
            .or_else(|| self.bus_fault())
            .or_else(|| self.joint_fault(now))
            .or_else(|| self.overrun(timing));
        self.machine.sensor_frame(sensor.valid);
        Inputs {
            y: self.measurement(),
            sensor_age,
            fault,
        }
    }

    /// The sensor frame: protocol class (done by the link), its angle into joint
    /// coordinates (the one place the raw angle is mapped), plausibility, joint status;
    /// a usable frame becomes the newest, stamped `now`.
    fn check_sensor(&mut self, inbox: &Inbox, now: Duration) -> SensorCheck {
        let mounting = self.cfg.mounting;
        let joint_frame = |s: SensorFrame| SensorFrame {
            angle_rad: s.angle_rad.map(|raw| mounting.joint_angle(raw)),
            ..s
        };
        let Some(s) = inbox.sensor.map(joint_frame) else {
            return SensorCheck {
                valid: false,
                fault: self.count_rejected(inbox.rejected),
            };
        };
        self.sensor.corrupt_streak = 0;
        if let Some(f) = self.implausible(&s) {
            return SensorCheck {
                valid: false,
                fault: Some(f),
            };
        }
        let st = s.status;
        let check = if st.deadman_latched || st.angle_fault || st.pressure_fault || st.valve_fault {
            let state = self.machine.state();
            let moving = state.is_active() && !matches!(state, State::Arming { .. });
            SensorCheck {
                valid: false,
                fault: moving.then(|| Fault::new(FaultKind::JointFault, f64::NAN)),
            }
        } else {
            // Arming also waits for the joint to report itself clear (its deadman and
            // e-stop latches reset by our fault reset).
            SensorCheck {
                valid: !self.joint_reports_fault(),
                fault: None,
            }
        };
        self.sensor.frame = Some(s);
        self.sensor.at = Some(now);
        check
    }

    /// A period without a usable frame that drained `rejected` unusable ones: the streak
    /// grows, and `corrupt_frames_max` in a row make feedback untrusted.
    fn count_rejected(&mut self, rejected: usize) -> Option<Fault> {
        if rejected == 0 {
            return None;
        }
        let streak = self
            .sensor
            .corrupt_streak
            .saturating_add(u32::try_from(rejected).unwrap_or(u32::MAX));
        self.sensor.corrupt_streak = streak;
        (streak >= self.cfg.safety.corrupt_frames_max)
            .then(|| Fault::new(FaultKind::SensorCorrupt, f64::from(streak)))
    }

    /// No usable sensor frame for longer than the timeout (or none yet).
    fn sensor_timeout(&self, age: Option<Duration>) -> Option<Fault> {
        let age_s = age.map_or(f64::INFINITY, |a| a.as_secs_f64());
        age.is_none_or(|a| a > self.bounds.sensor_timeout)
            .then(|| Fault::new(FaultKind::SensorTimeout, age_s))
    }

    /// Bus-off (or down), and error-passive where configured a fault.
    fn bus_fault(&self) -> Option<Fault> {
        match self.link.bus().state() {
            BusState::BusOff | BusState::Down => Some(Fault::new(FaultKind::BusOff, f64::NAN)),
            BusState::ErrorPassive if self.cfg.safety.error_passive_is_fault => {
                Some(Fault::new(FaultKind::BusErrorPassive, f64::NAN))
            }
            _ => None,
        }
    }

    /// Once the joint has sent a heartbeat: its loss, or a fault it reports while we
    /// drive it.
    fn joint_fault(&self, now: Duration) -> Option<Fault> {
        let hb = self.link.joint_heartbeat()?;
        let age = now.saturating_sub(hb.received_at);
        if age > self.bounds.heartbeat_timeout {
            return Some(Fault::new(FaultKind::JointHeartbeatLost, age.as_secs_f64()));
        }
        let driving = matches!(self.machine.state(), State::Running | State::Holding);
        (driving && self.joint_reports_fault()).then(|| Fault::new(FaultKind::JointFault, f64::NAN))
    }

    /// Too many deadlines missed in a row.
    fn overrun(&self, timing: &Timing) -> Option<Fault> {
        (timing.consecutive_overruns >= self.bounds.max_overruns)
            .then(|| Fault::new(FaultKind::Overrun, f64::from(timing.consecutive_overruns)))
    }

    /// Whether the joint's newest heartbeat reports a latched fault or e-stop.
    fn joint_reports_fault(&self) -> bool {
        self.link
            .joint_heartbeat()
            .is_some_and(|hb| matches!(hb.value.state, NodeState::Fault | NodeState::EStop))
    }

    /// Plausibility of a sensor frame: angle present and physical, pressures within the
    /// sensor's range, no joint fault bit, no impossible jump from the newest valid one.
    fn implausible(&self, s: &SensorFrame) -> Option<Fault> {
        let Some(theta) = s.angle_rad else {
            return Some(Fault::new(FaultKind::SensorImplausible, f64::NAN));
        };
        if !theta.is_finite() || theta.abs() > std::f64::consts::PI {
            return Some(Fault::new(FaultKind::SensorImplausible, theta));
        }
        let ps = self.cfg.plant.Ps;
        for p in [s.p1_pa, s.p2_pa].into_iter().flatten() {
            if !p.is_finite() || !(-0.05 * ps..=1.5 * ps).contains(&p) {
                return Some(Fault::new(FaultKind::SensorImplausible, p));
            }
        }
        if let Some(last) = self.sensor.frame.and_then(|f| f.angle_rad) {
            let step = (theta - last).abs();
            if step > self.cfg.safety.angle_step_max_deg.to_radians() {
                return Some(Fault::new(FaultKind::SensorImplausible, step));
            }
        }
        None
    }

    /// This period's measurement: the newest valid sensor frame's angle (NaN before the
    /// first) and load pressure, and the current last commanded.
    fn measurement(&self) -> Measurement {
        let frame = self.sensor.frame;
        Measurement {
            theta_rad: frame.and_then(|s| s.angle_rad).unwrap_or(f64::NAN),
            pl_pa: frame.and_then(|s| self.load_pressure(&s)),
            applied_current_a: self.applied_a,
        }
    }
}
