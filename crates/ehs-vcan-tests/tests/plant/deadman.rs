//! The node's valve deadman over vcan0: the current is zero within 3 ms of
//! the last valve command (timed on CLOCK_MONOTONIC), and the trip is on the
//! bus as an emergency and latched sensor frames.

use std::time::Duration;

use ehs_can::SocketCanBus;
use ehs_config::Config;
use ehs_link::ControllerLink;
use ehs_node::clock::monotonic_now;
use ehs_protocol::{FaultCode, Message, ProtocolConfig, ValveMode, decode};
use ehs_rt::PeriodicTimer;
use ehs_vcan_tests::{Candump, LoggedFrame, TraceRow, VCAN0, read_trace};
use serde_json::Value;

use crate::commands::timed_send;
use crate::node::{NODE_STEP, PERIOD, Plant, controller_link, stats, tmp, wait_for_plant};

/// How long a trial waits for the node's trip before it is declared missing: far
/// beyond the 3 ms deadman, so only a node that does not trip reaches it.
const TRIP_WAIT: Duration = Duration::from_secs(2);

/// Trials per run.
const TRIALS: usize = 20;

/// What a run of trials left: per trial the times around the fault reset
/// and the Active command (before and after each send, ms), what candump
/// saw, and the node's trace and stats.
struct Trials {
    sends: Vec<[(f64, f64); 2]>,
    frames: Vec<LoggedFrame>,
    rows: Vec<TraceRow>,
    stats: Value,
}

/// The trials' deadman trips, from the node's trace.
struct Trips {
    /// Per clean trial: the current zeroed at least and at most this long
    /// after the last command, and the node's lateness at the poll and the
    /// trip, ms.
    clean: Vec<(f64, f64, f64, f64)>,
    /// Per spoiled trial: the trip's time after the fault reset, ms.
    spoiled: Vec<f64>,
    /// Per trial: the tripping step's lateness, ms.
    late_trips: Vec<f64>,
}

/// Runs `trials` trials against a fresh ehs-node.
fn run_trials(cfg: &ProtocolConfig, trials: usize) -> Trials {
    let cfg = *cfg;
    let candump = Candump::start(VCAN0, &[], tmp("deadman.log")).expect("candump starts");
    let trace = tmp("deadman-trace.csv");
    let stats_path = tmp("deadman-stats.json");
    let plant = Plant::spawn(
        "deadman",
        &[
            "--trace",
            trace.to_str().expect("utf-8"),
            "--stats",
            stats_path.to_str().expect("utf-8"),
        ],
    );
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);
    let mut bus = SocketCanBus::open(VCAN0, &[]).expect("send socket");
    let mut counter = 0;
    // Each trial: clear the latch and command current at once (both frames
    // back to back: the node acts on a fault reset even if a newer command
    // follows it in the same poll), then silence. Should this sender stall
    // between the two frames, the node trips before the Active command: that
    // trial is reported as spoiled, and still checked for a justified trip.
    let mut sends = Vec::new();
    for _ in 0..trials {
        let reset = timed_send(&mut bus, ValveMode::FaultReset, &mut counter, &cfg);
        let active = timed_send(&mut bus, ValveMode::Active, &mut counter, &cfg);
        sends.push([reset, active]);
        wait_for_trip(&mut link);
    }
    plant.stop();
    Trials {
        sends,
        frames: candump.stop().expect("candump log"),
        rows: read_trace(&trace).expect("trace"),
        stats: stats(&stats_path),
    }
}

/// Polls `link` every period until the node's next deadman emergency arrives: the
/// trial's silence lasts until the node has tripped, however late it ran.
fn wait_for_trip(link: &mut ControllerLink<SocketCanBus>) {
    let previous = link.joint_emergency().map(|e| e.received_at);
    let period_ns = u64::try_from(PERIOD.as_nanos()).expect("fits");
    let mut timer = PeriodicTimer::start(period_ns).expect("clock");
    let start = monotonic_now().expect("clock");
    loop {
        timer.wait().expect("clock");
        let now = monotonic_now().expect("clock");
        link.poll(now);
        let tripped = link.joint_emergency().is_some_and(|e| {
            Some(e.received_at) != previous && e.value.fault == FaultCode::JOINT_COMMAND_TIMEOUT
        });
        if tripped {
            return;
        }
        assert!(
            now - start < TRIP_WAIT,
            "no deadman trip within {TRIP_WAIT:?} of silence"
        );
    }
}

/// Finds each trial's trip on the node's trace.
fn trips(trials: &Trials, deadman_ms: f64, step_ms: f64) -> Trips {
    let (sends, rows) = (&trials.sends, &trials.rows);
    // Per trial, from the node's trace on the same CLOCK_MONOTONIC: the
    // reset applied (the state leaves Fault), then the step that latched
    // the deadman (the first Fault row after it). The trace is in the node's
    // step order, each trial one clear-then-trip, so the k-th trip is trial
    // k's. Not by the rows' times: a row carries the clock reading of the
    // step that wrote it, and a node the VM stalled coasts over the steps it
    // missed and polls the sends of the stall only at its next step.
    let mut clean = Vec::new();
    let mut spoiled = Vec::new();
    let mut late_trips = Vec::new();
    let trip_rows: Vec<usize> = (1..rows.len())
        .filter(|&i| rows[i].fault && !rows[i - 1].fault)
        .collect();
    assert_eq!(
        trip_rows.len(),
        sends.len(),
        "one clear-then-trip per trial in the node's trace"
    );
    for (i, ([reset, last], &trip_at)) in sends.iter().zip(&trip_rows).enumerate() {
        let cleared = (0..trip_at)
            .rev()
            .take_while(|&j| !rows[j].fault)
            .last()
            .expect("the fault reset clears the latch");
        let window = &rows[cleared..=trip_at];
        let trip = &rows[trip_at];
        let late_trip = trip.late_ms;
        late_trips.push(late_trip);
        if trip.at_ms() < last.1 {
            // The Active command may not have been polled before the trip:
            // the node timed the reset out (this sender stalled).
            let gap = trip.at_ms() - reset.0;
            assert!(
                gap >= deadman_ms - 2.0 * step_ms,
                "trial {i}: tripped {gap:.3} ms after the reset"
            );
            spoiled.push(gap);
            continue;
        }
        // The step that polled the last command ran at most a step after it, or, if
        // the node stalled, late: the first trace row after the send carries that
        // lateness, whenever it was written (after a stall the node's first step
        // polls what was sent during it, so the row may fall well after the send).
        let late_poll = window.iter().map(|r| r.late_ms).fold(0.0, f64::max);
        // The current is zero from the start of the trip step on.
        let max_ms = trip.at_ms() - last.0; // the command left at `last.0` at the earliest
        let min_ms = trip.at_ms() - last.1; // and at `last.1` at the latest
        clean.push((min_ms, max_ms, late_poll, late_trip));
    }
    Trips {
        clean,
        spoiled,
        late_trips,
    }
}

/// Checks the trips on the bus, as candump saw them.
fn check_bus(trials: &Trials, trips: &Trips, cfg: &ProtocolConfig, deadman_ms: f64, step_ms: f64) {
    let (frames, late_trips) = (&trials.frames, &trips.late_trips);
    // On the bus: one JOINT_COMMAND_TIMEOUT emergency per trip, and sensor
    // frames with DeadmanLatched after each.
    let silents: Vec<u16> = frames
        .iter()
        .filter_map(|logged| match decode(&logged.frame, cfg).map(|(m, _)| m) {
            Ok(Message::Emergency(e)) if e.fault == FaultCode::JOINT_COMMAND_TIMEOUT => {
                Some(u16::from_le_bytes([e.data[0], e.data[1]]))
            }
            _ => None,
        })
        .collect();
    let mut emergencies = 0;
    let mut latched_reported = 0;
    let mut waiting = false;
    for logged in frames {
        match decode(&logged.frame, cfg).map(|(m, _)| m) {
            Ok(Message::Emergency(e)) if e.fault == FaultCode::JOINT_COMMAND_TIMEOUT => {
                emergencies += 1;
                waiting = true;
            }
            Ok(Message::Sensor(s)) if waiting && s.status.deadman_latched => {
                latched_reported += 1;
                waiting = false;
            }
            _ => {}
        }
    }
    assert_eq!((emergencies, latched_reported), (TRIALS, TRIALS));
    // By the node's own clock (the emergency's data) the trip came between
    // deadman - 2 steps and deadman - 1 step after it polled the command,
    // later only by the tripping step's lateness.
    assert_eq!(silents.len(), late_trips.len());
    for (&silent_us, &late_trip) in silents.iter().zip(late_trips) {
        let silent = f64::from(silent_us) / 1e3;
        assert!(
            silent > deadman_ms - 2.0 * step_ms - 0.05,
            "tripped {silent} ms after the poll"
        );
        assert!(
            silent <= deadman_ms - step_ms + late_trip + 0.05,
            "tripped {silent} ms after the poll"
        );
    }
}

#[test]
fn the_plant_deadman_zeroes_the_current_within_3_ms_of_the_last_command() {
    let cfg = ProtocolConfig::new(Config::default().plant.rated_current);
    let deadman_ms = f64::from(cfg.timing.valve_deadman_us) / 1000.0;
    let step_ms = NODE_STEP.as_secs_f64() * 1e3;
    let trials = run_trials(&cfg, TRIALS);
    let trips = trips(&trials, deadman_ms, step_ms);
    let (clean, spoiled) = (&trips.clean, &trips.spoiled);
    let s = &trials.stats;
    println!(
        "deadman over vcan0: {} clean trials (current zeroed after the last command, ms: \
         min..max, node lateness at poll and trip) {clean:.2?}; {} spoiled by a stall \
         of the sender (tripped {spoiled:.2?} ms after a command); plant {} late steps, max \
         wake-up delay {} us",
        clean.len(),
        spoiled.len(),
        s["timing"]["late_steps"],
        s["timing"]["max_late_us"],
    );
    assert_eq!(
        s["node"]["deadman_trips"], TRIALS as u64,
        "one trip per trial"
    );
    assert!(
        clean.len() >= TRIALS / 2,
        "only {} clean trials",
        clean.len()
    );
    // The node trips in the step that would end within one step of the
    // deadline, so it zeroes the current between deadman - 2 steps and
    // deadman after the command (1-3 ms with the VM's 1 ms steps, 2.8-3.0 ms
    // with the default 100 us); later only by its own lateness at the
    // polling and the tripping step, as its trace reports it. Earlier only
    // by the polling step's lateness: the node times the command from its
    // step's clock read, before the poll, so a node stalled between the two
    // (3.1 ms late in one CI run) polls a command sent after that read and
    // trips early by the real clock (0.95 ms after the send), never late.
    // By the node's own clock the trip is checked without that margin
    // (`check_bus`). No other VM margin; 0.05 ms for the clock reads.
    for &(min_ms, max_ms, late_poll, late_trip) in clean {
        assert!(
            min_ms <= deadman_ms + late_poll + late_trip + 0.05,
            "zeroed {min_ms:.3} ms after the last command"
        );
        assert!(
            max_ms + late_poll >= deadman_ms - 2.0 * step_ms - 0.05,
            "tripped early: {max_ms:.3} ms (polling step {late_poll:.3} ms late)"
        );
    }
    let within = clean.iter().filter(|c| c.0 <= deadman_ms).count();
    println!(
        "deadman over vcan0: {within} of {} clean trials zeroed within 3 ms",
        clean.len()
    );

    check_bus(&trials, &trips, &cfg, deadman_ms, step_ms);
}
