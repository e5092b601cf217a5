//! Phases 5 and 6: the period's fault latched and the stale-command check, what the
//! safety machine lets the valve have, and what goes on the bus (the valve command, the
//! heartbeat at its period, one emergency frame per latched fault and, for an operator
//! e-stop, an e-stop frame).

use std::time::Duration;

use ehs_can::CanBus;
use ehs_protocol::{EStopCause, FaultCode, ValveMode};
use ehs_safety::{Drive, Fault, FaultKind, State};

use super::codes::{fault_data, node_state, wire_fault_code};
use super::{Core, Step, Timing};

/// What phase 5 decided the valve gets.
#[derive(Clone, Copy, Debug)]
pub(super) struct Decision {
    /// The current commanded (joint coordinates), A.
    pub(super) current_a: f64,
    /// The command's mode.
    pub(super) mode: ValveMode,
}

impl Default for Decision {
    /// Nothing: zero current, valve disabled.
    fn default() -> Self {
        Self {
            current_a: 0.0,
            mode: ValveMode::Disabled,
        }
    }
}

impl<B: CanBus> Core<B> {
    /// Phase 5, first half: latches the period's fault (or, without one, starts a hold
    /// the law asked for); whether the command would energise the valve as the machine
    /// now stands (asked of a copy of it, which is what its tick will do).
    pub(crate) fn latch(&mut self, step: &mut Step) -> bool {
        if let Some(f) = step.law.fault {
            self.impose(f);
        }
        if let Some(at) = step.law.hold_at {
            self.reference.hold_at(at);
            self.machine.set_hold(true);
        }
        step.energise = !matches!(self.machine.clone().tick(), Drive::Off);
        step.energise
    }

    /// The stale-command check: an energising command computed from data older than the
    /// sensor timeout (`elapsed` since the period read the bus) is a deadline fault
    /// (category 0): it goes out as zero.
    pub(crate) fn check_stale(&mut self, step: &Step, elapsed: Duration, timing: &Timing) {
        if step.energise && elapsed > self.bounds.sensor_timeout {
            self.impose(Fault::new(
                FaultKind::Overrun,
                f64::from(timing.consecutive_overruns),
            ));
        }
    }

    /// The fault the joint stops, or has stopped, for (latched, or the cause of the ramp
    /// under way); `None` while it runs, or stops only because the operator asked.
    pub(crate) fn stop_cause(&self) -> Option<Fault> {
        match self.machine.state() {
            State::Faulted(f) | State::EStopped(f) | State::Stopping { cause: Some(f), .. } => {
                Some(f)
            }
            _ => None,
        }
    }

    /// Phase 5, second half: what the valve gets from the safety machine: nothing, the
    /// limited current, or the ramp.
    pub(crate) fn drive(&mut self, step: &mut Step) {
        step.decision = match self.machine.tick() {
            Drive::Off => Decision {
                current_a: 0.0,
                mode: if matches!(self.machine.state(), State::Arming { .. }) {
                    // Clears a latched deadman at the node; never energises.
                    ValveMode::FaultReset
                } else {
                    ValveMode::Disabled
                },
            },
            Drive::Control | Drive::Hold => Decision {
                current_a: self.cfg.limits.limit_current(
                    step.law.desired_a,
                    self.applied_a,
                    self.cfg.period_s,
                ),
                mode: ValveMode::Active,
            },
            Drive::Ramp(u) => Decision {
                current_a: u,
                mode: ValveMode::Active,
            },
        };
    }

    /// Phase 6, the valve command (a blend ends with the joint's activity).
    pub(crate) fn send_command(&mut self, step: &Step) {
        let decision = &step.decision;
        if decision.mode != ValveMode::Active {
            self.reference.active = self
                .reference
                .active
                .take()
                .filter(|_| self.machine.state().is_active());
        }
        self.send(decision.current_a, decision.mode);
    }

    /// Sends a valve command of `current_a` (joint coordinates; the valve gets it by
    /// the mounting's sign).
    pub(crate) fn send(&mut self, current_a: f64, mode: ValveMode) {
        let state = node_state(&self.machine.state());
        // A refused send shows up as a missing command at the valve node, whose
        // deadman then de-energises: the safe outcome. Bus faults are read from
        // the bus state each period.
        let valve_a = self.cfg.mounting.by_sign(current_a);
        let _ = self.link.send_command(valve_a, mode, state);
        self.applied_a = current_a;
    }

    /// Phase 6, after the valve command: the heartbeat at its period; one emergency
    /// frame (and, for e-stops, one e-stop frame) when a fault latches.
    pub(crate) fn housekeeping(&mut self, now: Duration) {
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
