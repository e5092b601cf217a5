//! Phase 3, the input checks: the sensor frame (plausibility, joint status, corrupt
//! streak, age), the bus state, e-stop frames, the joint's heartbeat and the deadline
//! monitor. The first fault found is kept.

use ehs_can::BusState;
use ehs_can::CanBus;
use ehs_protocol::{NodeState, SensorFrame};
use ehs_safety::{Fault, FaultKind, State};

use super::inbox::Inbox;
use super::{Core, Timing};

impl<B: CanBus> Core<B> {
    /// Checks this period's inputs, keeping the first fault in `fault`, and tells the
    /// safety machine whether the sensor frame counts as valid; the sensor age, s.
    pub(super) fn check_inputs(
        &mut self,
        inbox: &Inbox,
        timing: &Timing,
        fault: &mut Option<Fault>,
    ) -> f64 {
        let now = timing.now_s;
        let valid_frame = self.check_sensor(inbox, now, fault);
        let sensor_age = self.sensor_at_s.map_or(f64::INFINITY, |at| now - at);
        if sensor_age > self.sensor_timeout_s {
            note(Fault::new(FaultKind::SensorTimeout, sensor_age), fault);
        }

        // Bus, e-stop frames, joint heartbeat, timing.
        match self.link.bus().state() {
            BusState::BusOff | BusState::Down => {
                note(Fault::new(FaultKind::BusOff, f64::NAN), fault)
            }
            BusState::ErrorPassive if self.cfg.safety.error_passive_is_fault => {
                note(Fault::new(FaultKind::BusErrorPassive, f64::NAN), fault)
            }
            _ => {}
        }
        if inbox.estop_engaged {
            self.machine
                .fault(Fault::new(FaultKind::EStopBus, f64::NAN), self.applied_a);
        }
        if let Some(hb) = self.link.joint_heartbeat() {
            let age = now - hb.received_at.as_secs_f64();
            if age > self.heartbeat_timeout_s {
                note(Fault::new(FaultKind::JointHeartbeatLost, age), fault);
            }
            if self.joint_reports_fault()
                && matches!(self.machine.state(), State::Running | State::Holding)
            {
                note(Fault::new(FaultKind::JointFault, f64::NAN), fault);
            }
        }
        if timing.consecutive_overruns >= self.max_overruns {
            note(
                Fault::new(FaultKind::Overrun, f64::from(timing.consecutive_overruns)),
                fault,
            );
        }
        self.machine.sensor_frame(valid_frame);
        sensor_age
    }

    /// The sensor frame: protocol class (done by the link), plausibility, joint status;
    /// whether it counts towards arming.
    fn check_sensor(&mut self, inbox: &Inbox, now: f64, fault: &mut Option<Fault>) -> bool {
        let mut valid_frame = false;
        if let Some(s) = inbox.sensor {
            self.corrupt_streak = 0;
            match self.implausible(&s) {
                Some(f) => note(f, fault),
                None => {
                    let st = s.status;
                    if st.deadman_latched || st.angle_fault || st.pressure_fault || st.valve_fault {
                        if self.machine.state().is_active()
                            && !matches!(self.machine.state(), State::Arming { .. })
                        {
                            note(Fault::new(FaultKind::JointFault, f64::NAN), fault);
                        }
                    } else {
                        // Arming also waits for the joint to report itself clear
                        // (its deadman and e-stop latches reset by our fault reset).
                        valid_frame = !self.joint_reports_fault();
                    }
                    self.sensor = Some(s);
                    self.sensor_at_s = Some(now);
                    self.last_theta_rad = s.angle_rad;
                }
            }
        } else if inbox.rejected > 0 {
            self.corrupt_streak = self
                .corrupt_streak
                .saturating_add(u32::try_from(inbox.rejected).unwrap_or(u32::MAX));
            if self.corrupt_streak >= self.cfg.safety.corrupt_frames_max {
                note(
                    Fault::new(FaultKind::SensorCorrupt, f64::from(self.corrupt_streak)),
                    fault,
                );
            }
        }
        valid_frame
    }

    /// Whether the joint's newest heartbeat reports a latched fault or e-stop.
    fn joint_reports_fault(&self) -> bool {
        self.link
            .joint_heartbeat()
            .is_some_and(|hb| matches!(hb.value.state, NodeState::Fault | NodeState::EStop))
    }

    /// Plausibility of a sensor frame: angle present and physical, pressures within the
    /// sensor's range, no joint fault bit, no impossible jump.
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
        if let Some(last) = self.last_theta_rad {
            let step = (theta - last).abs();
            if step > self.cfg.safety.angle_step_max_deg.to_radians() {
                return Some(Fault::new(FaultKind::SensorImplausible, step));
            }
        }
        None
    }
}

/// Keeps the first fault found in a period.
pub(super) fn note(f: Fault, slot: &mut Option<Fault>) {
    if slot.is_none() {
        *slot = Some(f);
    }
}
