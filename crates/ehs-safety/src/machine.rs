//! The safety state machine: disabled -> arming -> armed -> running (<-> holding) ->
//! stopping -> disabled, and the latched faulted / e-stopped states.
//!
//! Rules: every fault latches with its code and reason; a category-0 fault removes
//! energy at once, a category-1 fault ramps the current down first; a reset only returns
//! to `Disabled` and never re-energises the valve; running again needs `Arm`, a run of
//! valid sensor frames, then `Start`. Allocation-free: it runs on the control thread.

use ehs_telemetry::StateCode;
use serde::Serialize;

use crate::fault::{Fault, StopCategory};

/// Where the joint is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum State {
    /// De-energised, waiting for `Arm`.
    Disabled,
    /// De-energised, counting consecutive valid sensor frames.
    Arming {
        /// Valid frames so far.
        valid_frames: u32,
    },
    /// De-energised, sensors trusted, waiting for `Start`.
    Armed,
    /// Closed-loop control of the trajectory.
    Running,
    /// Closed-loop control holding position at a soft limit.
    Holding,
    /// Category-1 ramp of the current to zero.
    Stopping {
        /// Current when the ramp began, A.
        from_a: f64,
        /// Time into the ramp, s.
        elapsed_s: f64,
        /// The fault that caused the stop (None for an operator stop or shutdown).
        cause: Option<Fault>,
    },
    /// Latched fault; de-energised.
    Faulted(Fault),
    /// Latched emergency stop; de-energised.
    EStopped(Fault),
}

impl From<&State> for StateCode {
    fn from(s: &State) -> Self {
        s.code()
    }
}

impl State {
    /// The state as every output reports it (the data it carries left out): the one
    /// mapping from the machine's state to the reported one.
    pub fn code(&self) -> StateCode {
        match self {
            Self::Disabled => StateCode::Disabled,
            Self::Arming { .. } => StateCode::Arming,
            Self::Armed => StateCode::Armed,
            Self::Running => StateCode::Running,
            Self::Holding => StateCode::Holding,
            Self::Stopping { .. } => StateCode::Stopping,
            Self::Faulted(_) => StateCode::Faulted,
            Self::EStopped(_) => StateCode::EStopped,
        }
    }

    /// The latched fault, if any.
    pub fn latched(&self) -> Option<Fault> {
        match self {
            Self::Faulted(f) | Self::EStopped(f) => Some(*f),
            _ => None,
        }
    }

    /// True while the machine intends to drive the valve (sensor faults matter).
    pub fn is_active(&self) -> bool {
        matches!(
            self,
            Self::Arming { .. }
                | Self::Armed
                | Self::Running
                | Self::Holding
                | Self::Stopping { .. }
        )
    }
}

/// An operator request.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Request {
    /// Start counting valid sensor frames towards `Armed`.
    Arm,
    /// Start closed-loop control (from `Armed`).
    Start,
    /// Controlled stop (category 1) to `Disabled`, or leave `Arming`/`Armed`.
    Stop,
    /// Clear a latched fault or e-stop: back to `Disabled`, de-energised.
    Reset,
}

/// Why a request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// The request does not apply in the current state.
    WrongState {
        /// The request.
        request: Request,
        /// The state's name.
        state: &'static str,
    },
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::WrongState { request, state } => {
                let hint = match request {
                    Request::Arm => "arm needs the disabled state (reset a latched fault first)",
                    Request::Start => "start needs the armed state (arm first)",
                    Request::Stop => "nothing to stop",
                    Request::Reset => "reset clears a latched fault or e-stop only",
                };
                write!(f, "{request:?} refused while {state}: {hint}")
            }
        }
    }
}

/// What the valve gets this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// De-energised: zero current, valve disabled.
    Off,
    /// Run the controller on the trajectory (limits still apply).
    Control,
    /// Run the controller holding position at the soft limit.
    Hold,
    /// Category-1 ramp: command exactly this current, A.
    Ramp(f64),
}

/// Safety machine settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MachineParams {
    /// Consecutive valid sensor frames needed to arm.
    pub arm_valid_frames: u32,
    /// Duration of the category-1 current ramp, s.
    pub ramp_s: f64,
    /// Control period, s.
    pub period_s: f64,
}

/// The state machine.
#[derive(Clone, Debug)]
pub struct Machine {
    state: State,
    params: MachineParams,
}

impl Machine {
    /// A machine in `Disabled`.
    pub fn new(params: MachineParams) -> Self {
        Self {
            state: State::Disabled,
            params,
        }
    }

    /// Replaces the settings; refused (false) while the machine is active, so that a
    /// ramp or an arming count never changes under way.
    pub fn set_params(&mut self, params: MachineParams) -> bool {
        if self.state.is_active() {
            return false;
        }
        self.params = params;
        true
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Applies an operator request.
    pub fn request(&mut self, request: Request, current_a: f64) -> Result<State, Refusal> {
        let next = match (request, self.state) {
            (Request::Arm, State::Disabled) => State::Arming { valid_frames: 0 },
            (Request::Start, State::Armed) => State::Running,
            (Request::Stop, State::Arming { .. } | State::Armed) => State::Disabled,
            (Request::Stop, State::Running | State::Holding) => State::Stopping {
                from_a: current_a,
                elapsed_s: 0.0,
                cause: None,
            },
            (Request::Reset, State::Faulted(_) | State::EStopped(_)) => State::Disabled,
            (request, state) => {
                return Err(Refusal::WrongState {
                    request,
                    state: state.code().name(),
                });
            }
        };
        self.state = next;
        Ok(next)
    }

    /// Reports a fault detected this cycle; whether it took effect. E-stops latch in
    /// every state; other faults only while the machine is active (a disabled joint
    /// cannot be stopped further). A category-0 fault overrides a running ramp, and so
    /// does a category-1 fault of the joint's own; another joint's controlled stop
    /// (`E501`) keeps a running ramp (an operator stop's ramp takes it as its cause,
    /// latched at the ramp's end; a fault's ramp keeps its own fault); a latched fault is
    /// never replaced.
    pub fn fault(&mut self, fault: Fault, current_a: f64) -> bool {
        if self.state.latched().is_some() {
            return false;
        }
        let estop = fault.kind.is_estop();
        if !estop && !self.state.is_active() {
            return false;
        }
        self.state = match (fault.kind.category(), estop, self.state) {
            (_, true, _) => State::EStopped(fault),
            (StopCategory::Cat1, false, State::Running | State::Holding) => State::Stopping {
                from_a: current_a,
                elapsed_s: 0.0,
                cause: Some(fault),
            },
            (StopCategory::Cat1, false, State::Stopping { cause: Some(_), .. })
                if fault.kind.is_other_joint() =>
            {
                return false;
            }
            (
                StopCategory::Cat1,
                false,
                State::Stopping {
                    from_a,
                    elapsed_s,
                    cause: None,
                },
            ) if fault.kind.is_other_joint() => State::Stopping {
                from_a,
                elapsed_s,
                cause: Some(fault),
            },
            _ => State::Faulted(fault),
        };
        true
    }

    /// Reports whether this cycle brought a valid sensor frame (counts towards arming;
    /// an invalid one restarts the count).
    pub fn sensor_frame(&mut self, valid: bool) {
        if let State::Arming { valid_frames } = self.state {
            let n = if valid { valid_frames + 1 } else { 0 };
            self.state = if n >= self.params.arm_valid_frames {
                State::Armed
            } else {
                State::Arming { valid_frames: n }
            };
        }
    }

    /// Enters or leaves the soft-limit hold while running.
    pub fn set_hold(&mut self, hold: bool) {
        self.state = match (self.state, hold) {
            (State::Running, true) => State::Holding,
            (s, _) => s,
        };
    }

    /// Advances one period and says what the valve gets.
    pub fn tick(&mut self) -> Drive {
        match self.state {
            State::Running => Drive::Control,
            State::Holding => Drive::Hold,
            State::Stopping {
                from_a,
                elapsed_s,
                cause,
            } => {
                let elapsed = elapsed_s + self.params.period_s;
                if elapsed >= self.params.ramp_s || from_a == 0.0 {
                    self.state = cause.map_or(State::Disabled, State::Faulted);
                    Drive::Off
                } else {
                    self.state = State::Stopping {
                        from_a,
                        elapsed_s: elapsed,
                        cause,
                    };
                    Drive::Ramp(from_a * (1.0 - elapsed / self.params.ramp_s))
                }
            }
            _ => Drive::Off,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fault::FaultKind;
    use proptest::prelude::*;

    const P: MachineParams = MachineParams {
        arm_valid_frames: 100,
        ramp_s: 0.02,
        period_s: 0.001,
    };

    #[test]
    fn settings_change_only_while_inactive() {
        let fewer = MachineParams {
            arm_valid_frames: 3,
            ..P
        };
        let mut m = running();
        assert!(!m.set_params(fewer), "refused while running");
        m.fault(Fault::new(FaultKind::EStopOperator, 0.0), 0.0);
        assert!(m.set_params(fewer), "accepted while e-stopped");
        assert!(m.state().latched().is_some(), "the latch stays");
        m.request(Request::Reset, 0.0).unwrap();
        m.request(Request::Arm, 0.0).unwrap();
        for _ in 0..3 {
            m.sensor_frame(true);
        }
        assert_eq!(m.state(), State::Armed, "the new count applies");
    }

    fn running() -> Machine {
        let mut m = Machine::new(P);
        m.request(Request::Arm, 0.0).unwrap();
        for _ in 0..100 {
            m.sensor_frame(true);
        }
        assert_eq!(m.state(), State::Armed);
        m.request(Request::Start, 0.0).unwrap();
        m
    }

    #[test]
    fn arming_needs_a_hundred_consecutive_valid_frames() {
        let mut m = Machine::new(P);
        m.request(Request::Arm, 0.0).unwrap();
        for _ in 0..99 {
            m.sensor_frame(true);
        }
        m.sensor_frame(false);
        for _ in 0..99 {
            m.sensor_frame(true);
        }
        assert_eq!(m.state(), State::Arming { valid_frames: 99 });
        m.sensor_frame(true);
        assert_eq!(m.state(), State::Armed);
        assert_eq!(m.tick(), Drive::Off);
    }

    #[test]
    fn category_0_removes_energy_in_the_same_cycle_and_latches() {
        let mut m = running();
        assert_eq!(m.tick(), Drive::Control);
        let f = Fault::new(FaultKind::SensorTimeout, 0.004);
        m.fault(f, 0.005);
        assert_eq!(m.tick(), Drive::Off);
        assert_eq!(m.state(), State::Faulted(f));
        // A later fault does not replace the first one.
        m.fault(Fault::new(FaultKind::Overrun, 2.0), 0.0);
        assert_eq!(m.state().latched(), Some(f));
    }

    #[test]
    fn category_1_ramps_to_zero_within_the_ramp_then_latches() {
        let mut m = running();
        let f = Fault::new(FaultKind::AngleLimit, 1.1);
        m.fault(f, 0.008);
        let mut last = 0.008;
        let mut ticks = 0;
        while let Drive::Ramp(u) = m.tick() {
            assert!(u < last && u > 0.0);
            last = u;
            ticks += 1;
        }
        assert_eq!(ticks, 19);
        assert_eq!(m.state(), State::Faulted(f));
    }

    #[test]
    fn a_category_0_fault_during_a_ramp_cuts_it_short() {
        let mut m = running();
        m.fault(Fault::new(FaultKind::TrackingError, 0.1), 0.008);
        assert!(matches!(m.tick(), Drive::Ramp(_)));
        let f = Fault::new(FaultKind::BusOff, 1.0);
        m.fault(f, 0.007);
        assert_eq!(m.tick(), Drive::Off);
        assert_eq!(m.state(), State::Faulted(f));
    }

    #[test]
    fn another_joints_controlled_stop_keeps_a_running_ramp() {
        // An operator stop's ramp takes the fault as its cause, and latches it at its end.
        let mut m = running();
        m.request(Request::Stop, 0.008).unwrap();
        assert!(matches!(m.tick(), Drive::Ramp(_)));
        let f = Fault::new(FaultKind::OtherJointControlledStop, 1.0);
        assert!(m.fault(f, 0.007));
        let mut ticks = 1;
        while let Drive::Ramp(_) = m.tick() {
            ticks += 1;
        }
        assert_eq!(ticks, 19, "the ramp goes on as it was");
        assert_eq!(m.state(), State::Faulted(f));
        // A fault's ramp keeps its own fault.
        let mut m = running();
        let first = Fault::new(FaultKind::AngleLimit, 1.1);
        assert!(m.fault(first, 0.008));
        assert!(!m.fault(f, 0.008));
        while m.tick() != Drive::Off {}
        assert_eq!(m.state(), State::Faulted(first));
        // The joint's own category-1 fault during a ramp latches at once, as before.
        let mut m = running();
        m.request(Request::Stop, 0.008).unwrap();
        let own = Fault::new(FaultKind::TrackingError, 0.2);
        assert!(m.fault(own, 0.007));
        assert_eq!(m.state(), State::Faulted(own));
    }

    #[test]
    fn a_fault_takes_effect_only_where_it_changes_the_state() {
        let mut m = Machine::new(P);
        assert!(!m.fault(Fault::new(FaultKind::SensorTimeout, 1.0), 0.0));
        assert!(m.fault(Fault::new(FaultKind::EStopBus, f64::NAN), 0.0));
        assert!(!m.fault(Fault::new(FaultKind::EStopOperator, f64::NAN), 0.0));
    }

    #[test]
    fn estop_latches_from_every_state_and_reset_never_energises() {
        for setup in [Machine::new(P), running()] {
            let mut m = setup;
            let f = Fault::new(FaultKind::EStopOperator, 1.0);
            m.fault(f, 0.004);
            assert_eq!(m.state(), State::EStopped(f));
            assert_eq!(m.tick(), Drive::Off);
            assert!(m.request(Request::Start, 0.0).is_err());
            assert!(m.request(Request::Arm, 0.0).is_err());
            m.request(Request::Reset, 0.0).unwrap();
            assert_eq!(m.state(), State::Disabled);
            assert_eq!(m.tick(), Drive::Off);
        }
    }

    #[test]
    fn an_operator_stop_ramps_to_disabled_without_latching() {
        let mut m = running();
        m.request(Request::Stop, 0.006).unwrap();
        while m.tick() != Drive::Off {}
        assert_eq!(m.state(), State::Disabled);
    }

    #[test]
    fn faults_while_disabled_are_ignored_but_estops_are_not() {
        let mut m = Machine::new(P);
        m.fault(Fault::new(FaultKind::SensorTimeout, 1.0), 0.0);
        assert_eq!(m.state(), State::Disabled);
        let refusal = m.request(Request::Start, 0.0).unwrap_err();
        assert!(refusal.to_string().contains("arm first"), "{refusal}");
    }

    /// Random operator requests, faults and frames: once a fault latches, the valve is
    /// not driven again until Reset, Arm, enough valid frames and Start, in that order.
    #[derive(Clone, Copy, Debug)]
    enum Event {
        Req(Request),
        Fault(usize),
        Frame(bool),
        Hold,
    }

    fn event() -> impl Strategy<Value = Event> {
        prop_oneof![
            prop::sample::select(vec![
                Request::Arm,
                Request::Start,
                Request::Stop,
                Request::Reset
            ])
            .prop_map(Event::Req),
            (0..FaultKind::ALL.len()).prop_map(Event::Fault),
            prop::bool::weighted(0.97).prop_map(Event::Frame),
            Just(Event::Hold),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn a_latched_fault_never_re_energises_by_itself(events in prop::collection::vec(event(), 1..400)) {
            let mut m = Machine::new(MachineParams { arm_valid_frames: 5, ..P });
            // Progress since the last latch: 0 none, 1 reset, 2 armed, 3 started.
            let mut latched = false;
            let mut progress = 0;
            for e in events {
                match e {
                    Event::Req(r) => {
                        if m.request(r, 0.005).is_ok() && latched {
                            progress = match (r, progress) {
                                (Request::Reset, _) => 1,
                                (Request::Arm, 1) => 2,
                                (Request::Start, 2) => 3,
                                (_, p) => p,
                            };
                        }
                    }
                    Event::Fault(i) => {
                        m.fault(Fault::new(FaultKind::ALL[i], 1.0), 0.005);
                    }
                    Event::Frame(v) => m.sensor_frame(v),
                    Event::Hold => m.set_hold(true),
                }
                if let Some(f) = m.state().latched() {
                    latched = true;
                    progress = 0;
                    prop_assert_eq!(m.tick(), Drive::Off, "latched {:?}", f);
                    continue;
                }
                let drive = m.tick();
                if latched && progress < 3 {
                    prop_assert_eq!(drive, Drive::Off, "re-energised after a latch without the restart sequence");
                }
            }
        }
    }
}
