//! The simulated valve/joint node, stepped in 100 us steps without real time.

use std::time::Duration;

use ehs_can::CanBus;
use ehs_link::{JointNodeLink, LinkError};
use ehs_model::{DeadTime, Plant, PlantParams, PlantState, chamber_pressures_pa};
use ehs_protocol::{
    EStopSource, FaultCode, Message, NodeState, ProtocolConfig, RawFrame, SensorFrame,
    SensorStatus, ValveCommand, ValveMode,
};

use crate::faults::{FaultInjector, FaultStats, Outgoing};
use crate::heartbeat_watch::HeartbeatWatch;
use crate::node_options::whole_steps;
pub use crate::node_options::{NodeError, NodeOptions};
pub use crate::node_stats::{NodeStats, Truth};
use crate::valve_fault::{ValveFaultInjector, ValveFaultStatus};

/// The node's default step: it polls the bus, checks its deadman and
/// integrates the plant every 100 us (10 kHz).
pub const STEP: Duration = Duration::from_micros(100);
/// The longest step: one sensor period at 1 kHz (the plant is then still
/// integrated in 100 us RK4 substeps, `[plant] rk4_step_s`).
pub const MAX_STEP: Duration = Duration::from_millis(1);

/// Largest |angle| the sensor frame can carry, rad.
const MAX_ANGLE_RAD: f64 = 3.2767;
/// Largest pressure the sensor frame can carry, Pa.
const MAX_PRESSURE_PA: f64 = 65.534e6;
/// E-stop sources the node obeys.
const ESTOP_SOURCES: [EStopSource; 3] = [
    EStopSource::ExternalButton,
    EStopSource::Operator,
    EStopSource::Controller,
];

/// What missed steps left for the next step: the ticks of the periodic streams that
/// passed, and the node time of the first of them (the next step is late from then).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Owed {
    sensor: bool,
    heartbeat: bool,
    since: Option<Duration>,
}

/// The simulated joint node: valve command handling with deadman, the plant
/// integrated step by step, the dead time on the reported measurement, and
/// sensor, heartbeat and emergency frames.
#[derive(Debug)]
pub struct JointNode {
    plant: Plant,
    ps_pa: f64,
    eta: f64,
    delay: DeadTime<PlantState>,
    cfg: ProtocolConfig,
    step: Duration,
    sensor_every: u64,
    heartbeat_every: u64,
    deadman: Duration,
    steps: u64,
    epoch: Option<Duration>,
    mode: ValveMode,
    current_a: f64,
    peak_current_a: f64,
    deadline: Option<Duration>,
    last_command_at: Option<Duration>,
    last_command_late: Duration,
    deadman_latched: bool,
    heartbeat: HeartbeatWatch,
    heartbeat_lost: bool,
    estop_latched: bool,
    fault: FaultCode,
    pending: Option<(RawFrame, Duration)>,
    /// The newest output of the dead-time line: what the sensor reports.
    seen: PlantState,
    /// Ticks of the sensor and heartbeat streams passed in missed steps, not yet sent.
    owed: Owed,
    faults: FaultInjector,
    valve: ValveFaultInjector,
    valve_current_a: f64,
    stats: NodeStats,
}

impl JointNode {
    /// A node simulating `plant`, at rest at the initial angle holding
    /// gravity, valve disabled.
    pub fn new(
        plant: &PlantParams,
        cfg: &ProtocolConfig,
        options: &NodeOptions,
    ) -> Result<Self, NodeError> {
        plant.validate().map_err(|e| NodeError::Plant {
            key: e.key,
            reason: e.reason,
        })?;
        let sensor_period = Duration::from_micros(u64::from(cfg.timing.sensor_period_us));
        let heartbeat_period = Duration::from_micros(u64::from(cfg.timing.heartbeat_period_us));
        let step = options.step;
        if !(STEP..=MAX_STEP).contains(&step) || step.as_nanos() % STEP.as_nanos() != 0 {
            return Err(NodeError::Setting(format!(
                "the node step must be a multiple of 100 us up to 1000 us, got {} us",
                step.as_micros()
            )));
        }
        let sensor_every = whole_steps(sensor_period, step, "bus.timing.sensor_period_us")?;
        let heartbeat_every =
            whole_steps(heartbeat_period, step, "bus.timing.heartbeat_period_us")?;
        if options.deadman < step * 3 {
            return Err(NodeError::Setting(format!(
                "the deadman must be at least 3 node steps ({} us), got {} us",
                (step * 3).as_micros(),
                options.deadman.as_micros()
            )));
        }
        if !(options.initial_angle_rad.is_finite()
            && options.initial_angle_rad.abs() <= MAX_ANGLE_RAD)
        {
            return Err(NodeError::Setting(format!(
                "initial angle must be within ±{MAX_ANGLE_RAD} rad, got {}",
                options.initial_angle_rad
            )));
        }
        options.faults.validate(sensor_period, step)?;

        let mut model = Plant::new(plant);
        let d = *model.coeffs();
        let theta = options.initial_angle_rad;
        let start = PlantState {
            theta_rad: theta,
            omega_rad_s: 0.0,
            pl_pa: d.load_torque_nm(theta, 0.0) / d.a1r,
            xv_m: 0.0,
        };
        model.set_state(start);
        Ok(Self {
            plant: model,
            ps_pa: plant.Ps,
            eta: plant.eta,
            delay: DeadTime::from_seconds(plant.dead_time_s, sensor_period.as_secs_f64(), start),
            cfg: *cfg,
            step,
            sensor_every,
            heartbeat_every,
            deadman: options.deadman,
            steps: 0,
            epoch: None,
            mode: ValveMode::Disabled,
            current_a: 0.0,
            peak_current_a: 0.0,
            deadline: None,
            last_command_at: None,
            last_command_late: Duration::ZERO,
            deadman_latched: false,
            heartbeat: HeartbeatWatch::new(Duration::from_micros(u64::from(
                cfg.timing.heartbeat_timeout_us,
            ))),
            heartbeat_lost: false,
            estop_latched: false,
            fault: FaultCode::NONE,
            pending: None,
            seen: start,
            owed: Owed::default(),
            faults: FaultInjector::new(options.faults, step),
            valve: ValveFaultInjector::new(options.valve_faults),
            valve_current_a: 0.0,
            stats: NodeStats::default(),
        })
    }

    /// One step: poll the bus (at monotonic time `now`), act on commands and
    /// e-stops, check the deadman, send what is due, integrate one step.
    /// Returns the true plant at a sensor tick. Allocation-free.
    pub fn step<B: CanBus>(&mut self, link: &mut JointNodeLink<B>, now: Duration) -> Option<Truth> {
        let t = self.time();
        // The schedule's start: the earliest `now - t` seen, so that a late
        // first step does not hide later lateness.
        let offset = now.saturating_sub(t);
        let epoch = self.epoch.map_or(offset, |e| e.min(offset));
        self.epoch = Some(epoch);
        // How late this step's work is: since the first step it stands for (the steps
        // coasted over included).
        let late = now.saturating_sub(epoch + self.owed.since.unwrap_or(t));
        let poll = link.poll(now);
        if poll.controller_heartbeat.is_some() {
            self.heartbeat.seen(now);
        }
        if poll.estop.is_some_and(|e| e.engaged) && !self.estop_latched {
            self.estop_latched = true;
            self.stats.estops += 1;
            self.outputs_off();
            self.raise(link, FaultCode::JOINT_ESTOP, [0; 4]);
        }
        if let Some(command) = poll.command {
            self.stats.commands += 1;
            self.last_command_at = Some(now);
            self.last_command_late = late;
            let ttl = Duration::from_millis(u64::from(command.ttl_ms)).min(self.deadman);
            self.deadline = Some(now + ttl);
            if poll.fault_reset {
                self.fault_reset(link, now);
            }
            self.apply(&command);
        }
        self.check_deadman(link, now, late);
        self.check_heartbeat(link, now);

        if let Some((frame, due)) = self.pending
            && t >= due
        {
            self.pending = None;
            self.send_raw(link, &frame, t);
        }
        let mut truth = None;
        let sensor_tick = self.steps % self.sensor_every == 0;
        if sensor_tick || self.owed.sensor {
            self.stats.merged_sensor_frames += u64::from(sensor_tick && self.owed.sensor);
            truth = Some(Truth {
                t,
                state: self.plant.state(),
                current_a: self.current_a,
                peak_current_a: self.peak_current_a,
                node_state: self.node_state(),
                late,
            });
            self.peak_current_a = self.current_a.abs();
            self.send_sensor(link, t, sensor_tick);
        }
        let heartbeat_tick = self.steps % self.heartbeat_every == 0;
        self.stats.merged_heartbeats += u64::from(heartbeat_tick && self.owed.heartbeat);
        if (heartbeat_tick || self.owed.heartbeat) && !self.faults.silenced(t) {
            let sent = link.send_heartbeat(self.node_state(), self.fault);
            self.note(sent);
        }
        self.owed = Owed::default();
        self.integrate(t);
        truth
    }

    /// Integrates the plant over `steps` node steps the loop missed (it woke that many
    /// steps late): the valve current in force drives it, as it did the real valve, and
    /// the dead-time line takes the sensor ticks among them; nothing is polled or sent.
    /// The next [`step`](Self::step) polls, checks the deadman on the node's own clock,
    /// and sends at most one frame per stream for the ticks passed (the merged ones are
    /// counted); it reports itself late from the first missed step on (`Truth::late`,
    /// the deadman's emergency). Allocation-free.
    pub fn coast(&mut self, steps: u64) {
        for _ in 0..steps {
            let t = self.time();
            self.owed.since.get_or_insert(t);
            if self.steps % self.sensor_every == 0 {
                self.seen = self.delay.push(self.plant.state());
                self.stats.merged_sensor_frames += u64::from(self.owed.sensor);
                self.owed.sensor = true;
            }
            if self.steps % self.heartbeat_every == 0 {
                self.stats.merged_heartbeats += u64::from(self.owed.heartbeat);
                self.owed.heartbeat = true;
            }
            self.stats.missed_steps += 1;
            self.integrate(t);
        }
    }

    /// One step of the valve and the plant at node time `t`.
    fn integrate(&mut self, t: Duration) {
        self.valve_current_a = self.valve.current_a(t, self.current_a, &self.plant);
        self.plant
            .advance(self.valve_current_a, 0.0, self.step.as_secs_f64());
        self.peak_current_a = self.peak_current_a.max(self.current_a.abs());
        self.steps += 1;
        self.stats.steps = self.steps;
    }

    /// Node time: steps run times the step.
    pub fn time(&self) -> Duration {
        Duration::from_nanos((self.step.as_nanos() as u64).saturating_mul(self.steps))
    }

    /// The node's step.
    pub fn step_period(&self) -> Duration {
        self.step
    }

    /// The true (undelayed) plant state.
    pub fn plant_state(&self) -> PlantState {
        self.plant.state()
    }

    /// The coil current applied now, A (before the plant's own saturation).
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// The current that drove the spool over the last step, A: the coil current unless a
    /// valve fault is in force (its negative for a reversed valve, the frozen opening's
    /// current for a stuck one).
    pub fn valve_current_a(&self) -> f64 {
        self.valve_current_a
    }

    /// What the injected valve faults do now.
    pub fn valve_fault_status(&self) -> ValveFaultStatus {
        self.valve.status()
    }

    /// The valve mode in force.
    pub fn mode(&self) -> ValveMode {
        self.mode
    }

    /// The state reported in heartbeats.
    pub fn node_state(&self) -> NodeState {
        if self.estop_latched {
            NodeState::EStop
        } else if self.deadman_latched || self.heartbeat_lost {
            NodeState::Fault
        } else {
            match self.mode {
                ValveMode::Active => NodeState::Running,
                ValveMode::Hold => NodeState::Holding,
                ValveMode::Disabled | ValveMode::FaultReset => NodeState::Disarmed,
            }
        }
    }

    /// The latched fault (`NONE` if none).
    pub fn fault(&self) -> FaultCode {
        self.fault
    }

    /// Whether the deadman is latched.
    pub fn deadman_latched(&self) -> bool {
        self.deadman_latched
    }

    /// Whether the loss of the controller's heartbeat is latched.
    pub fn heartbeat_lost(&self) -> bool {
        self.heartbeat_lost
    }

    /// Counts of what the node did.
    pub fn stats(&self) -> NodeStats {
        self.stats
    }

    /// Counts of the injected faults.
    pub fn fault_stats(&self) -> FaultStats {
        self.faults.stats()
    }

    fn latched(&self) -> bool {
        self.deadman_latched || self.heartbeat_lost || self.estop_latched
    }

    /// The code of a latch still in force after a partial reset.
    fn latched_fault(&self) -> FaultCode {
        if self.estop_latched {
            FaultCode::JOINT_ESTOP
        } else if self.heartbeat_lost {
            FaultCode::JOINT_HEARTBEAT_LOST
        } else if self.deadman_latched {
            FaultCode::JOINT_COMMAND_TIMEOUT
        } else {
            FaultCode::NONE
        }
    }

    fn outputs_off(&mut self) {
        self.mode = ValveMode::Disabled;
        self.current_a = 0.0;
    }

    /// Clears the latched deadman, the heartbeat loss if the controller's
    /// heartbeat is back, and the e-stop latch if no source still requests a
    /// stop; outputs stay off. Announces "all faults cleared" when nothing
    /// is latched any more.
    fn fault_reset<B: CanBus>(&mut self, link: &mut JointNodeLink<B>, now: Duration) {
        self.outputs_off();
        let engaged = ESTOP_SOURCES
            .iter()
            .any(|&s| link.estop(s).is_some_and(|e| e.value.engaged));
        let mut cleared = false;
        if self.deadman_latched {
            self.deadman_latched = false;
            cleared = true;
        }
        if self.heartbeat_lost && !self.heartbeat.expired(now) {
            self.heartbeat_lost = false;
            cleared = true;
        }
        if self.estop_latched && !engaged {
            self.estop_latched = false;
            cleared = true;
        }
        if cleared {
            self.stats.fault_resets += 1;
            self.fault = self.latched_fault();
            if !self.latched() {
                self.emergency(link, FaultCode::NONE, [0; 4]);
            }
        }
    }

    /// Applies a usable command (a fault reset was handled before).
    fn apply(&mut self, command: &ValveCommand) {
        if self.latched() || command.mode == ValveMode::FaultReset {
            self.outputs_off();
            return;
        }
        self.mode = command.mode;
        self.current_a = match command.mode {
            ValveMode::Active => command.current_a,
            ValveMode::Disabled | ValveMode::Hold | ValveMode::FaultReset => 0.0,
        };
    }

    /// Latches the deadman in the step that would end within one step of the
    /// deadline: the set point is never applied longer than the deadline
    /// after the command was polled, nor (with polls one step apart) after
    /// it was on the bus, as long as the node's steps run on time: in all,
    /// within the deadman plus how late the polling and the tripping steps
    /// ran. The emergency's data: bytes 0-1 the time since the last usable
    /// command was polled, us (u16); byte 2 how late the step that polled it
    /// ran, byte 3 how late this step (`late`) ran, both in 0.1 ms rounded
    /// up (u8); all saturating.
    fn check_deadman<B: CanBus>(
        &mut self,
        link: &mut JointNodeLink<B>,
        now: Duration,
        late: Duration,
    ) {
        let Some(deadline) = self.deadline else {
            return;
        };
        if self.deadman_latched || now + self.step * 2 <= deadline {
            return;
        }
        self.deadman_latched = true;
        self.stats.deadman_trips += 1;
        self.outputs_off();
        let since = self
            .last_command_at
            .map_or(Duration::ZERO, |at| now.saturating_sub(at));
        let silent = u16::try_from(since.as_micros())
            .unwrap_or(u16::MAX)
            .to_le_bytes();
        let tenths = |d: Duration| u8::try_from(d.as_micros().div_ceil(100)).unwrap_or(u8::MAX);
        let data = [
            silent[0],
            silent[1],
            tenths(self.last_command_late),
            tenths(late),
        ];
        self.raise(link, FaultCode::JOINT_COMMAND_TIMEOUT, data);
    }

    /// Latches the loss of the controller's heartbeat in the first step at
    /// least `heartbeat_timeout_us` after the newest one: outputs off, state
    /// `Fault`, one emergency `JOINT_HEARTBEAT_LOST` whose bytes 0-1 are the
    /// time since that heartbeat was polled, ms (u16, saturating).
    fn check_heartbeat<B: CanBus>(&mut self, link: &mut JointNodeLink<B>, now: Duration) {
        if self.heartbeat_lost || !self.heartbeat.expired(now) {
            return;
        }
        self.heartbeat_lost = true;
        self.stats.heartbeat_losses += 1;
        self.outputs_off();
        let silent = self.heartbeat.silent_for(now).unwrap_or_default();
        let ms = u16::try_from(silent.as_millis())
            .unwrap_or(u16::MAX)
            .to_le_bytes();
        self.raise(link, FaultCode::JOINT_HEARTBEAT_LOST, [ms[0], ms[1], 0, 0]);
    }

    fn raise<B: CanBus>(&mut self, link: &mut JointNodeLink<B>, fault: FaultCode, data: [u8; 4]) {
        self.fault = fault;
        self.emergency(link, fault, data);
    }

    fn emergency<B: CanBus>(
        &mut self,
        link: &mut JointNodeLink<B>,
        fault: FaultCode,
        data: [u8; 4],
    ) {
        let t = self.time();
        if !self.faults.silenced(t) {
            let sent = link.send_emergency(fault, data);
            self.note(sent);
        }
    }

    /// The sensor frame for the delayed state: the angle and pressures it
    /// cannot represent are reported invalid with their fault bit.
    fn sensor_frame(&self, seen: &PlantState) -> SensorFrame {
        let theta = seen.theta_rad;
        let angle_rad = (theta.is_finite() && theta.abs() <= MAX_ANGLE_RAD).then_some(theta);
        let (p1, p2) = chamber_pressures_pa(seen.pl_pa, self.ps_pa, self.eta);
        // A gauge reading cannot go below 0 Pa (the model has no cavitation).
        let pressure = |p: f64| p.is_finite().then(|| p.clamp(0.0, MAX_PRESSURE_PA));
        let (p1_pa, p2_pa) = (pressure(p1), pressure(p2));
        SensorFrame {
            status: SensorStatus {
                deadman_latched: self.deadman_latched,
                angle_fault: angle_rad.is_none(),
                pressure_fault: p1_pa.is_none() || p2_pa.is_none(),
                valve_fault: false,
            },
            angle_rad,
            p1_pa,
            p2_pa,
        }
    }

    /// Sends the sensor frame; at a sensor `tick` the dead-time line takes the state
    /// first (a frame owed for a missed tick reports what the line gave then).
    fn send_sensor<B: CanBus>(&mut self, link: &mut JointNodeLink<B>, t: Duration, tick: bool) {
        if tick {
            self.seen = self.delay.push(self.plant.state());
        }
        if self.faults.silenced(t) {
            return;
        }
        let frame = self.faults.sensor_values(t, self.sensor_frame(&self.seen));
        let raw = match link.encode(&Message::Sensor(frame)) {
            Ok(raw) => raw,
            Err(error) => {
                self.note_error(error);
                return;
            }
        };
        match self.faults.sensor_frame(t, raw, &self.cfg) {
            Outgoing::Send(raw) => self.send_raw(link, &raw, t),
            Outgoing::Drop => {}
            Outgoing::Delay(raw, due) => self.pending = Some((raw, due)),
        }
    }

    fn send_raw<B: CanBus>(&mut self, link: &mut JointNodeLink<B>, raw: &RawFrame, t: Duration) {
        if !self.faults.silenced(t) {
            let sent = link.send_raw(raw);
            self.note(sent);
        }
    }

    fn note(&mut self, result: Result<(), LinkError>) {
        if let Err(error) = result {
            self.note_error(error);
        }
    }

    fn note_error(&mut self, error: LinkError) {
        match error {
            LinkError::Bus(_) => self.stats.tx_errors += 1,
            _ => self.stats.encode_errors += 1,
        }
        self.stats.first_tx_error.get_or_insert(error);
    }
}
