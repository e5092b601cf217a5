//! Phases 5 and 6: what the safety machine lets the valve have, and what goes on the bus
//! (the valve command, the heartbeat at its period, one emergency frame per latched
//! fault and, for an operator e-stop, an e-stop frame).

use std::time::Duration;

use ehs_can::CanBus;
use ehs_protocol::{EStopCause, FaultCode, ValveMode};
use ehs_safety::{Drive, Fault, FaultKind, State};

use super::codes::{fault_data, node_state, wire_fault_code};
use super::law::LawOutput;
use super::{Core, Timing};

/// What phase 5 decided the valve gets.
#[derive(Clone, Copy, Debug)]
pub(super) struct Decision {
    /// The current commanded, A.
    pub(super) current_a: f64,
    /// The command's mode.
    pub(super) mode: ValveMode,
}

impl<B: CanBus> Core<B> {
    /// Phase 5: latches the period's fault (or, without one, starts a hold the law
    /// asked for), then what the valve gets from the safety machine: nothing, the
    /// limited current, or the ramp. An energising command computed from data older
    /// than the sensor timeout (`elapsed`, asked only then) is stale: a deadline fault,
    /// zero.
    pub(super) fn decide(
        &mut self,
        law: &LawOutput,
        timing: &Timing,
        elapsed: impl FnOnce() -> Duration,
    ) -> Decision {
        if let Some(f) = law.fault {
            self.machine.fault(f, self.applied_a);
        }
        if let Some(at) = law.hold_at {
            self.reference.hold_at(at);
            self.machine.set_hold(true);
        }
        let (current_a, mode) = match self.machine.tick() {
            Drive::Off => {
                let mode = if matches!(self.machine.state(), State::Arming { .. }) {
                    // Clears a latched deadman at the node; never energises.
                    ValveMode::FaultReset
                } else {
                    ValveMode::Disabled
                };
                (0.0, mode)
            }
            Drive::Control | Drive::Hold => (
                self.cfg
                    .limits
                    .limit_current(law.desired_a, self.applied_a, self.cfg.period_s),
                ValveMode::Active,
            ),
            Drive::Ramp(u) => (u, ValveMode::Active),
        };
        if mode == ValveMode::Active && elapsed() > self.bounds.sensor_timeout {
            self.machine.fault(
                Fault::new(FaultKind::Overrun, f64::from(timing.consecutive_overruns)),
                self.applied_a,
            );
            return Decision {
                current_a: 0.0,
                mode: ValveMode::Disabled,
            };
        }
        Decision { current_a, mode }
    }

    /// Phase 6: the valve command (a blend ends with the joint's activity), then the
    /// heartbeat and the emergency frames.
    pub(super) fn send_outputs(&mut self, decision: &Decision, now: Duration) {
        if decision.mode != ValveMode::Active {
            self.reference.active = self
                .reference
                .active
                .take()
                .filter(|_| self.machine.state().is_active());
        }
        self.send(decision.current_a, decision.mode);
        self.housekeeping(now);
    }

    /// Sends a valve command.
    pub(super) fn send(&mut self, current_a: f64, mode: ValveMode) {
        let state = node_state(&self.machine.state());
        // A refused send shows up as a missing command at the valve node, whose
        // deadman then de-energises: the safe outcome. Bus faults are read from
        // the bus state each period.
        let _ = self.link.send_command(current_a, mode, state);
        self.applied_a = current_a;
    }

    /// Heartbeat at its period; one emergency frame (and, for e-stops, one e-stop
    /// frame) when a fault latches.
    fn housekeeping(&mut self, now: Duration) {
        let state = self.machine.state();
        let latched = state.latched();
        if latched.is_some() && self.reported_fault.is_none() {
            self.reported_fault = latched;
            if let Some(f) = latched {
                let _ = self
                    .link
                    .send_emergency(wire_fault_code(f.kind), fault_data(f.kind.code()));
                if f.kind == FaultKind::EStopOperator {
                    let _ = self.link.send_estop(EStopCause::OperatorRequest, true);
                }
            }
        }
        let due = self
            .last_heartbeat
            .is_none_or(|at| now.saturating_sub(at) >= self.bounds.heartbeat_period);
        if due {
            self.last_heartbeat = Some(now);
            let code = latched.map_or(FaultCode::NONE, |f| wire_fault_code(f.kind));
            let _ = self.link.send_heartbeat(node_state(&state), code);
        }
    }
}
