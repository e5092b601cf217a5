//! Phase 4, the control law and the checks that need it (predictor divergence, tracking
//! error, trip limits on the measured and the predicted state, the soft band).

use ehs_can::CanBus;
use ehs_control::{Implausible, Measurement};
use ehs_protocol::SensorFrame;
use ehs_safety::{Fault, FaultKind, JointReading, State};
use ehs_trajectory::{RefSample, Trajectory};

use super::Core;
use super::inputs::note;

impl<B: CanBus> Core<B> {
    /// While running or holding and no fault was found: the law on the reference and
    /// the checks that need it (faults into `fault`). The desired current, A (0 when
    /// not driving).
    pub(super) fn control(&mut self, now: f64, y: &Measurement, fault: &mut Option<Fault>) -> f64 {
        let mut desired = 0.0;
        let driving = matches!(self.machine.state(), State::Running | State::Holding);
        if driving && fault.is_none() {
            let t = now - self.started_at_s;
            let (theta_meas, pl) = (y.theta_rad, y.pl_pa);
            let r = match (self.machine.state(), &self.active) {
                (State::Holding, _) => self.hold_ref,
                (_, Some(blend)) => blend.sample(t),
                (_, None) => RefSample::at_rest(theta_meas),
            };
            desired = self.controller.step(y, &r);
            self.last_reference = r;
            let used = self.controller.state_used();
            let divergence = self.controller.divergence().theta_rad;
            let delayed_ref = self.ref_history.push(r.pos_rad);
            // First: a broken valve (category 0) outranks the trips it also causes.
            if let Some(implausible) = self.controller.estimates().implausible {
                note(
                    Fault::new(FaultKind::EstimateImplausible, ratio(implausible)),
                    fault,
                );
            }
            if divergence.abs() > self.cfg.safety.divergence_max_deg.to_radians() {
                note(
                    Fault::new(FaultKind::PredictorDivergence, divergence),
                    fault,
                );
            }
            let tracking = theta_meas - delayed_ref;
            if tracking.abs() > self.cfg.safety.tracking_error_max_deg.to_radians() {
                note(Fault::new(FaultKind::TrackingError, tracking), fault);
            }
            let a1r = self.a1r_m3_rad;
            let s = self.sensor.unwrap_or(SensorFrame {
                status: Default::default(),
                angle_rad: None,
                p1_pa: None,
                p2_pa: None,
            });
            for theta in [theta_meas, used.theta_rad] {
                let reading = JointReading {
                    theta_rad: theta,
                    omega_rad_s: used.omega_rad_s,
                    p1_pa: s.p1_pa,
                    p2_pa: s.p2_pa,
                    torque_nm: pl.map(|p| a1r * p),
                };
                if let Some(f) = self.cfg.limits.trip(&reading) {
                    note(f, fault);
                }
            }
            if fault.is_none()
                && self.machine.state() == State::Running
                && self.cfg.limits.outside_soft_band(used.theta_rad)
            {
                self.hold_ref =
                    RefSample::at_rest(self.cfg.limits.clamp_to_soft_band(used.theta_rad));
                self.machine.set_hold(true);
            }
        }
        desired
    }

    pub(super) fn load_pressure(&self, s: &SensorFrame) -> Option<f64> {
        match (s.p1_pa, s.p2_pa) {
            (Some(p1), Some(p2)) => Some(p1 - self.cfg.plant.eta * p2),
            _ => None,
        }
    }
}

/// An implausible estimate's value, relative to the model's.
fn ratio(implausible: Implausible) -> f64 {
    match implausible {
        Implausible::FlowGain(r) | Implausible::Supply(r) | Implausible::Inertia(r) => r,
    }
}
