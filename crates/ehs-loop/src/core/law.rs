//! Phase 4, the control law and the checks that need it (predictor divergence, tracking
//! error, trip limits on the measured and the predicted state, the soft band).

use std::time::Duration;

use ehs_can::CanBus;
use ehs_control::{Implausible, Measurement, PlantState};
use ehs_protocol::SensorFrame;
use ehs_safety::{Fault, FaultKind, JointReading, State};
use ehs_trajectory::RefSample;

use super::Core;
use super::inputs::Inputs;

/// What phase 4 found.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LawOutput {
    /// The law's current, A (0 when it did not run).
    pub(super) desired_a: f64,
    /// The period's first fault: the inputs' or, if they found none, the law's checks'.
    pub(super) fault: Option<Fault>,
    /// Without a fault, where to hold: running, the predicted angle left the soft band.
    pub(super) hold_at: Option<RefSample>,
}

impl<B: CanBus> Core<B> {
    /// While running or holding and the inputs found no fault: the law on the reference
    /// at `now` and the checks that need it.
    pub(super) fn control(&mut self, now: Duration, inputs: &Inputs) -> LawOutput {
        let state = self.machine.state();
        if inputs.fault.is_some() || !matches!(state, State::Running | State::Holding) {
            return LawOutput {
                desired_a: 0.0,
                fault: inputs.fault,
                hold_at: None,
            };
        }
        let y = &inputs.y;
        let r = self.reference.sample(state, now, y.theta_rad);
        let desired_a = self.controller.step(y, &r);
        let delayed_ref_rad = self.reference.drive(r);
        let used = self.controller.state_used();
        let fault = self.law_fault(y, &used, delayed_ref_rad);
        let limits = &self.cfg.limits;
        let hold_at = (fault.is_none()
            && state == State::Running
            && limits.outside_soft_band(used.theta_rad))
        .then(|| RefSample::at_rest(limits.clamp_to_soft_band(used.theta_rad)));
        LawOutput {
            desired_a,
            fault,
            hold_at,
        }
    }

    /// The law's checks in their order, the first fault found: an implausible estimate
    /// (a broken valve, category 0, outranks the trips it also causes), the predictor's
    /// divergence, the tracking error against the reference one dead time ago
    /// (`delayed_ref_rad`), the trip limits on the measured, then the predicted state
    /// (`used`).
    fn law_fault(&self, y: &Measurement, used: &PlantState, delayed_ref_rad: f64) -> Option<Fault> {
        let safety = &self.cfg.safety;
        let divergence = self.controller.divergence().theta_rad;
        let tracking = y.theta_rad - delayed_ref_rad;
        self.controller
            .estimates()
            .implausible
            .map(|i| Fault::new(FaultKind::EstimateImplausible, ratio(i)))
            .or_else(|| {
                (divergence.abs() > safety.divergence_max_deg.to_radians())
                    .then(|| Fault::new(FaultKind::PredictorDivergence, divergence))
            })
            .or_else(|| {
                (tracking.abs() > safety.tracking_error_max_deg.to_radians())
                    .then(|| Fault::new(FaultKind::TrackingError, tracking))
            })
            .or_else(|| self.trip(y, used))
    }

    /// The trip limits on the measured angle, then on the predicted one (with the
    /// predicted velocity, the newest valid frame's pressures and the torque from `y`'s
    /// load pressure).
    fn trip(&self, y: &Measurement, used: &PlantState) -> Option<Fault> {
        let a1r = self.cfg.plant.piston_area_m2() * self.cfg.plant.R;
        let s = self.sensor.frame.unwrap_or(SensorFrame {
            status: Default::default(),
            angle_rad: None,
            p1_pa: None,
            p2_pa: None,
        });
        [y.theta_rad, used.theta_rad].into_iter().find_map(|theta| {
            self.cfg.limits.trip(&JointReading {
                theta_rad: theta,
                omega_rad_s: used.omega_rad_s,
                p1_pa: s.p1_pa,
                p2_pa: s.p2_pa,
                torque_nm: y.pl_pa.map(|p| a1r * p),
            })
        })
    }

    /// The load pressure of a frame with both chamber pressures (joint coordinates: by
    /// the mounting's sign), Pa.
    pub(super) fn load_pressure(&self, s: &SensorFrame) -> Option<f64> {
        match (s.p1_pa, s.p2_pa) {
            (Some(p1), Some(p2)) => Some(self.cfg.mounting.by_sign(p1 - self.cfg.plant.eta * p2)),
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
