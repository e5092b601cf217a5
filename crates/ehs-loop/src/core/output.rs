//! Phases 5 and 6: what the safety machine lets the valve have, and what goes on the bus
//! (the valve command, the heartbeat at its period, one emergency frame per latched
//! fault and, for an operator e-stop, an e-stop frame).

use ehs_can::CanBus;
use ehs_protocol::{EStopCause, FaultCode, ValveMode};
use ehs_safety::{Drive, Fault, FaultKind, State};

use super::codes::{fault_data, node_state, wire_fault_code};
use super::{Core, Timing};

impl<B: CanBus> Core<B> {
    /// Phase 5: latches this period's `fault`, then what the valve gets from the safety
    /// machine: nothing, the limited current, or the ramp. An energising command
    /// computed from data older than the sensor timeout (`elapsed_s`, asked only then)
    /// is stale: a deadline fault, zero.
    pub(super) fn decide(
        &mut self,
        fault: Option<Fault>,
        desired: f64,
        timing: &Timing,
        elapsed_s: impl FnOnce() -> f64,
    ) -> (f64, ValveMode) {
        if let Some(f) = fault {
            self.machine.fault(f, self.applied_a);
        }
        let (current, mode) = match self.machine.tick() {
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
                    .limit_current(desired, self.applied_a, self.cfg.period_s),
                ValveMode::Active,
            ),
            Drive::Ramp(u) => (u, ValveMode::Active),
        };
        if mode == ValveMode::Active && elapsed_s() > self.sensor_timeout_s {
            self.machine.fault(
                Fault::new(FaultKind::Overrun, f64::from(timing.consecutive_overruns)),
                self.applied_a,
            );
            return (0.0, ValveMode::Disabled);
        }
        (current, mode)
    }

    /// Phase 6: the valve command, then the heartbeat and the emergency frames.
    pub(super) fn send_outputs(&mut self, current: f64, mode: ValveMode, now: f64) {
        if mode != ValveMode::Active {
            self.active = self
                .active
                .take()
                .filter(|_| self.machine.state().is_active());
        }
        self.send(current, mode);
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
    fn housekeeping(&mut self, now: f64) {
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
        if now - self.last_heartbeat_s >= self.heartbeat_period_s {
            self.last_heartbeat_s = now;
            let code = latched.map_or(FaultCode::NONE, |f| wire_fault_code(f.kind));
            let _ = self.link.send_heartbeat(node_state(&state), code);
        }
    }
}
