//! The node's deadman trip after a signal to ehsd: found in the node's
//! record and trace, and checked against the acceptance criteria.

use ehs_link::MAX_FRAMES_PER_POLL;
use ehs_protocol::{FaultCode, Message, Stream, ValveCommand, ValveMode};
use ehs_vcan_tests::TraceRow;

use crate::clock::diff_ms;
use crate::node::{MATCH_NS, NODE_STEP, NodeView, row_index};
use crate::setup::Setup;

/// The node's sensor ticks and the commands it received in the 5 ms
/// before the sensor tick in row `trip`: `t ms (late ms)` per tick, `t
/// mode/counter` per command, relative to that tick; and the emergencies it
/// sent meanwhile.
pub(crate) fn trip_context(node: &NodeView, trip: usize) -> String {
    let at = node.rows[trip].at_ns;
    let from = at.saturating_sub(5_000_000);
    let ticks: Vec<String> = node
        .rows
        .iter()
        .filter(|r| (from..=at).contains(&r.at_ns))
        .map(|r| format!("{:.3} ({:.3})", diff_ms(r.at_ns, at), r.late_ms))
        .collect();
    let mut commands = Vec::new();
    let mut emergencies = Vec::new();
    for f in node
        .frames
        .iter()
        .filter(|f| (from..=at).contains(&f.at_ns))
    {
        match f.msg {
            Message::ValveCommand(c) => commands.push(format!(
                "{:.3} {:?}/{}",
                diff_ms(f.at_ns, at),
                c.mode,
                f.counter
            )),
            Message::Emergency(e) => {
                emergencies.push(format!(
                    "{:.3} {:?} {:?}",
                    diff_ms(f.at_ns, at),
                    e.fault,
                    e.data
                ));
            }
            _ => {}
        }
    }
    format!(
        "trip: ticks {} | commands {} | emergencies {}",
        ticks.join(" "),
        commands.join(" "),
        emergencies.join(" ")
    )
}

/// The node's deadman trip after a signal to ehsd, from the node's record
/// (step times) and trace.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Trip {
    /// The last valve command the node received before it tripped.
    pub(crate) last: ValveCommand,
    /// The step that polled it, and how late that step ran.
    pub(crate) poll_ns: u64,
    pub(crate) poll_late_ms: f64,
    /// The node's last sensor tick before that step (the step before it, or
    /// the one before that).
    pub(crate) tick_before_poll_ns: u64,
    /// The step that latched the deadman (it sent the emergency), and how
    /// late it ran.
    pub(crate) trip_ns: u64,
    pub(crate) trip_late_ms: f64,
    /// The first trace row from the tripping step on.
    pub(crate) trip_row: usize,
    /// The emergency frame's figures (the node's clock): time since the
    /// poll, and the lateness of the polling and the tripping steps (0.1 ms
    /// units, rounded up).
    pub(crate) silent_ms: f64,
    pub(crate) reported_late_ms: (f64, f64),
    /// The current the node applied at its last sensor tick before the
    /// signal.
    pub(crate) at_signal_a: f64,
    /// When the signal was sent.
    pub(crate) signalled_ns: u64,
}

impl Trip {
    /// From the step that polled the last command to the tripping step.
    pub(crate) fn polled_ms(&self) -> f64 {
        diff_ms(self.trip_ns, self.poll_ns)
    }

    /// Upper bound on how long the current outlived the last command on the
    /// bus: the command was not there yet when the step before the polling
    /// one polled. That step ran at most one step plus the polling step's
    /// lateness before it (the steps are on a fixed grid, a late step is
    /// followed by back-to-back ones), and not before the last sensor tick
    /// before the polling step.
    pub(crate) fn zeroed_ms(&self) -> f64 {
        let step_ns = u64::try_from(NODE_STEP.as_nanos()).expect("fits");
        let grid = self
            .poll_ns
            .saturating_sub(step_ns + (self.poll_late_ms * 1e6) as u64);
        diff_ms(self.trip_ns, grid.max(self.tick_before_poll_ns))
    }

    pub(crate) fn summary(&self) -> String {
        format!(
            "current zeroed at most {:.3} ms after the last command was on the bus ({:.3} ms \
             after the node polled it; emergency: {:.3} ms), node lateness {:.3} ms at the poll \
             and {:.3} ms at the trip (emergency: {:.1}, {:.1}); tripped {:.3} ms after the \
             signal; node current at the signal {:.6} A, last command {:?} {:.6} A",
            self.zeroed_ms(),
            self.polled_ms(),
            self.silent_ms,
            self.poll_late_ms,
            self.trip_late_ms,
            self.reported_late_ms.0,
            self.reported_late_ms.1,
            diff_ms(self.trip_ns, self.signalled_ns),
            self.at_signal_a,
            self.last.mode,
            self.last.current_a
        )
    }
}

/// Whether the node receives `msg` (rather than sends it).
fn received_by_node(msg: &Message) -> bool {
    !matches!(
        msg.stream(),
        Stream::Sensor | Stream::HeartbeatJoint | Stream::EmergencyJoint | Stream::EStopJoint
    )
}

/// The lateness of the node step stamped `at_ns`: from its trace row if it
/// was a sensor tick (microseconds), else as the emergency reported it
/// (0.1 ms, rounded up).
fn step_late_ms(rows: &[TraceRow], at_ns: u64, reported_ms: f64) -> f64 {
    row_index(rows, at_ns).map_or(reported_ms, |i| rows[i].late_ms)
}

/// Finds the trip that followed `signal` sent at `signalled_ns`. An error
/// (nothing to measure) if the node was not energised at that moment: its
/// deadman had tripped already (a stall of ehsd), or ehsd did not drive it yet.
pub(crate) fn deadman_trip(
    node: &NodeView,
    signalled_ns: u64,
    signal: &str,
) -> Result<Trip, String> {
    let rows = &node.rows;
    let before = rows
        .partition_point(|r| r.at_ns < signalled_ns)
        .checked_sub(1)
        .unwrap_or_else(|| panic!("no trace row before the {signal}"));
    let at_signal = rows[before];
    if at_signal.fault {
        let since = rows[..before]
            .iter()
            .rposition(|r| !r.fault)
            .map_or(0, |i| i + 1);
        return Err(format!(
            "the node's deadman had latched {:.3} ms before the {signal}; {}; command \
             receive counters {}",
            diff_ms(signalled_ns, rows[since].at_ns),
            trip_context(node, since),
            node.stats["node"]["rx"]["ValveCommand"]
        ));
    }
    if at_signal.current_a == 0.0 {
        return Err(format!("the node applied no current at the {signal}"));
    }
    let (trip_ns, emergency) = node
        .frames
        .iter()
        .find_map(|f| match f.msg {
            Message::Emergency(e)
                if e.fault == FaultCode::JOINT_COMMAND_TIMEOUT && f.at_ns > at_signal.at_ns =>
            {
                Some((f.at_ns, e))
            }
            _ => None,
        })
        .unwrap_or_else(|| {
            let end = rows[rows.len() - 1];
            panic!(
                "no deadman trip after the {signal}: no JOINT_COMMAND_TIMEOUT emergency, and at \
                 its last sensor tick ({:.3} ms after the signal) the node applied {} A",
                diff_ms(end.at_ns, signalled_ns),
                end.current_a
            )
        });
    let trip_row = rows.partition_point(|r| r.at_ns + MATCH_NS < trip_ns);
    let first_fault = (before + 1..rows.len()).find(|&i| rows[i].fault);
    assert_eq!(
        first_fault,
        Some(trip_row),
        "{signal}: the trace's first Fault row after the signal is not the tripping step's \
         (trip at {:.3} ms after the signal)",
        diff_ms(trip_ns, signalled_ns)
    );
    // A usable command polled in the tripping step itself would have renewed
    // the deadline: the last one is from an earlier step.
    let half_step = u64::try_from(NODE_STEP.as_nanos() / 2).expect("fits");
    let (poll_ns, last) = node
        .commands()
        .filter(|(at, _)| at + half_step < trip_ns)
        .last()
        .unwrap_or_else(|| panic!("the node received no valve command before its trip"));
    let tick_before_poll_ns = rows
        .iter()
        .rev()
        .find(|r| r.at_ns + MATCH_NS < poll_ns)
        .unwrap_or_else(|| panic!("no sensor tick before the step that polled the last command"))
        .at_ns;
    // The evidence rests on every step polling the whole queue: a poll that
    // hit its bound (64 frames, after a long stall of the node) may have
    // left the command for the next step.
    let window = tick_before_poll_ns.saturating_sub(5_000_000)..=trip_ns;
    let mut received: Vec<u64> = node
        .frames
        .iter()
        .filter(|f| window.contains(&f.at_ns) && received_by_node(&f.msg))
        .map(|f| f.at_ns)
        .collect();
    received.sort_unstable();
    let fullest = received
        .chunk_by(|a, b| b - a <= MATCH_NS)
        .map(<[u64]>::len)
        .max()
        .unwrap_or(0);
    if fullest >= MAX_FRAMES_PER_POLL {
        return Err(format!(
            "a node step near the trip received {fullest} frames (a poll at its bound of \
             {MAX_FRAMES_PER_POLL}, after a stall of the node)"
        ));
    }
    let reported_late_ms = (
        f64::from(emergency.data[2]) / 10.0,
        f64::from(emergency.data[3]) / 10.0,
    );
    Ok(Trip {
        last,
        poll_ns,
        tick_before_poll_ns,
        poll_late_ms: step_late_ms(rows, poll_ns, reported_late_ms.0),
        trip_ns,
        trip_late_ms: step_late_ms(rows, trip_ns, reported_late_ms.1),
        trip_row,
        silent_ms: f64::from(u16::from_le_bytes([emergency.data[0], emergency.data[1]])) / 1e3,
        reported_late_ms,
        at_signal_a: at_signal.current_a,
        signalled_ns,
    })
}

/// The deadman's acceptance criteria for one trip: ehsd had the valve
/// energised; the current was zero within the deadman of the last command,
/// later only by the node's own reported lateness; the deadman latched and
/// stayed latched, de-energised, to the end of the node's run.
pub(crate) fn check_trip(trip: &Trip, node: &NodeView, setup: &Setup, signal: &str) {
    let deadman = setup.deadman_ms();
    let step = NODE_STEP.as_secs_f64() * 1e3;
    let what = format!("{signal}: {trip:?}");
    assert_eq!(
        trip.last.mode,
        ValveMode::Active,
        "{what}: ehsd's last command was not Active"
    );
    assert!(
        trip.last.current_a != 0.0,
        "{what}: ehsd's last command carried no current"
    );
    // The node applied it until the trip (its sensor ticks in between).
    let rows = &node.rows;
    for r in rows[..trip.trip_row]
        .iter()
        .filter(|r| r.at_ns + MATCH_NS >= trip.poll_ns)
    {
        assert_eq!(
            r.current_a, trip.last.current_a,
            "{what}: the node did not apply the command it polled: {r:?}"
        );
    }

    let zeroed = trip.zeroed_ms();
    let allowed = deadman + trip.poll_late_ms + trip.trip_late_ms + 0.05;
    assert!(
        zeroed <= allowed,
        "{signal}: the current was zeroed up to {zeroed:.3} ms after ehsd's last command was on \
         the bus; allowed: the {deadman} ms deadman plus the node's lateness at the poll \
         ({:.3} ms) and at the trip ({:.3} ms)",
        trip.poll_late_ms,
        trip.trip_late_ms
    );
    let polled = trip.polled_ms();
    assert!(
        polled >= deadman - 2.0 * step - 0.05,
        "{signal}: tripped early, {polled:.3} ms after the poll"
    );
    // By the node's own clock (the emergency's data), as in tests/plant.rs.
    assert!(
        (trip.silent_ms - polled).abs() <= 0.005,
        "{signal}: the emergency reports {:.3} ms since the poll, the record {polled:.3} ms",
        trip.silent_ms
    );
    assert!(
        trip.silent_ms > deadman - 2.0 * step - 0.05
            && trip.silent_ms <= deadman - step + trip.trip_late_ms + 0.05,
        "{signal}: tripped {:.3} ms after the poll by the node's clock (tripping step {:.3} ms \
         late)",
        trip.silent_ms,
        trip.trip_late_ms
    );

    // Latched from the tripping step to the end of the run, de-energised: no
    // current at any sensor tick from then on, and none in between (the peak
    // since the previous tick) once that tick is itself past the trip.
    for (i, r) in rows.iter().enumerate().skip(trip.trip_row) {
        let since_trip = rows[i - 1].at_ns + MATCH_NS >= trip.trip_ns;
        assert!(
            r.fault && r.current_a == 0.0 && (!since_trip || r.peak_current_a == 0.0),
            "{signal}: {:.3} ms after the trip the node left the latch or carried current: {r:?}",
            diff_ms(r.at_ns, trip.trip_ns)
        );
    }
    assert!(
        rows.len() > trip.trip_row + 20,
        "{signal}: only {} sensor ticks after the trip",
        rows.len() - trip.trip_row
    );
    let resets = node
        .commands()
        .filter(|(at, c)| *at >= trip.trip_ns && c.mode == ValveMode::FaultReset)
        .count();
    assert_eq!(resets, 0, "{signal}: fault resets after the trip");
    let mut latched_frames = 0;
    for f in node.frames.iter().filter(|f| f.at_ns >= trip.trip_ns) {
        if let Message::Sensor(s) = f.msg {
            assert!(
                s.status.deadman_latched,
                "{signal}: a sensor frame {:.3} ms after the trip without DeadmanLatched",
                diff_ms(f.at_ns, trip.trip_ns)
            );
            latched_frames += 1;
        }
    }
    assert!(
        latched_frames > 0,
        "{signal}: no sensor frame after the trip"
    );
    let n = &node.stats["node"];
    assert_eq!(n["deadman_latched"], true, "{signal}: node stats {n}");
    assert_eq!(n["state"], "Fault", "{signal}: node stats {n}");
}
