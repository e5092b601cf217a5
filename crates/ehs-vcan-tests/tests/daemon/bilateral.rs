//! Both hips: ehsd driving two joints on vcan0 (`left` node id 1, `right`
//! node id 2), one ehs-node process serving both node ids. A SIGKILL of
//! ehsd: each node's deadman zeroes its current within 3 ms of the last
//! command, on its own trace clock. A stuck valve on the left only: ehsd
//! trips, stops both joints, and both nodes' currents reach zero.

use std::os::unix::process::ExitStatusExt as _;
use std::time::Duration;

use ehs_protocol::ValveMode;
use nix::sys::signal::Signal;
use serde_json::Value;

use crate::clock::{diff_ms, mono_ns};
use crate::ehsd::{WATCH_CYCLES, describe, latched};
use crate::energise::{black_box, energise_with};
use crate::node::{MATCH_NS, NODE_STEP, NodeView, Plant, node_load};
use crate::report::{measure, report};
use crate::setup::Setup;
use crate::trips::{check_trip, deadman_trip};
use crate::watch::Watch;

/// The node ids of the two joints, in the order of their `[[joint]]` tables.
const NODE_IDS: [u8; 2] = [1, 2];
/// The two joints, both on `[bus] interface` (vcan0), with the top-level
/// sections (ehsd warns of the bus load of two joints on one bus: 57 %).
const JOINTS: &str = r#"
[[joint]]
name = "left"
node_id = 1

[[joint]]
name = "right"
node_id = 2
"#;
/// Sensor periods each node runs latched after the kill before it is
/// stopped (by its own clock: 50 ms at 1 kHz).
const LATCHED_PERIODS: usize = 50;
/// When node 1's valve sticks, s of node time (since ehs-node started): after
/// ehsd runs (checked on the node's trace, not assumed).
const STUCK_AFTER_S: u64 = 8;
/// The longest wait for ehsd to trip on the stuck valve (a guard, not a
/// measurement: the valve sticks at node time `STUCK_AFTER_S`).
const TRIP_WAIT: Duration = Duration::from_secs(120);

/// The node process serving both node ids, with `extra` arguments.
fn spawn_both(setup: &Setup, extra: &[&str]) -> Plant {
    Plant::spawn_nodes(setup, "run", &NODE_IDS, extra)
}

#[test]
fn sigkill_of_ehsd_driving_both_hips_makes_each_node_deadman_zero_its_current_within_3_ms() {
    let setup = Setup::with_joints("bilateral-sigkill", JOINTS);
    measure("SIGKILL, both hips", || {
        let (plant, mut ehsd) = energise_with(&setup, "run", spawn_both(&setup, &[]))?;
        let ehsd_cpu = ehsd.proc.cpu_share();
        let mut watches: Vec<Watch> = NODE_IDS
            .iter()
            .map(|&id| Watch::open(&setup.node_cfg(id)))
            .collect();
        let killed_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGKILL).expect("signal ehsd");
        let status = ehsd.proc.wait(Duration::from_secs(10)).expect("ehsd exits");
        assert_eq!(status.signal(), Some(libc::SIGKILL), "ehsd exit: {status}");
        for watch in &mut watches {
            watch.latched_sensor_frames(LATCHED_PERIODS, Duration::from_secs(10));
        }
        let nodes = plant.stop_all();
        for (node, id) in nodes.iter().zip(NODE_IDS) {
            let signal = format!("SIGKILL, node id {id}");
            let trip = deadman_trip(node, killed_ns, &signal)
                .map_err(|e| format!("{e} [{}]", black_box(&setup)))?;
            report(&format!(
                "{signal} (requests took {}; ehsd {:.0} % of a CPU; {}): {}",
                ehsd.request_times(),
                ehsd_cpu * 100.0,
                node_load(node),
                trip.summary()
            ));
            check_trip(&trip, node, &setup, &signal);
            let later = node.commands().filter(|(at, _)| *at > trip.trip_ns).count();
            assert_eq!(later, 0, "{signal}: valve commands after ehsd was killed");
        }
        Ok(())
    });
}

#[test]
fn a_stuck_valve_on_one_hip_trips_ehsd_and_zeroes_both_nodes_currents() {
    let setup = Setup::with_joints("bilateral-stuck", JOINTS);
    measure("stuck left valve, both hips", || {
        let stuck = STUCK_AFTER_S.to_string();
        let extra = ["--fault-node", "1", "--stuck-valve-after", &stuck];
        let (plant, ehsd) = energise_with(&setup, "run", spawn_both(&setup, &extra))?;
        let tripped = ehsd.wait_for("faulted", TRIP_WAIT, latched)?;
        // The nodes run on under the faulted ehsd (its Disabled commands).
        let after = ehsd.run_cycles(&tripped, WATCH_CYCLES);
        let (status, _log) = ehsd.terminate();
        let nodes = plant.stop_all();
        // Node time t is step t / step, which ran at the loop's start plus
        // one step plus t on CLOCK_MONOTONIC.
        let started_ns = nodes[0].stats["started_at_mono_ns"]
            .as_u64()
            .expect("started_at_mono_ns");
        let step_ns = u64::try_from(NODE_STEP.as_nanos()).expect("fits");
        let stuck_ns = started_ns + step_ns + STUCK_AFTER_S * 1_000_000_000;
        driven_when_stuck(&nodes[0], stuck_ns)?;
        check_joint_faults(&tripped);
        let faults = |n: &NodeView| n.stats["node"]["faults"]["valve_stuck_opening_m"].clone();
        assert!(faults(&nodes[0]).is_f64(), "node id 1 not stuck");
        assert!(faults(&nodes[1]).is_null(), "node id 2 stuck too");
        let mut zeroed = Vec::new();
        for (node, id) in nodes.iter().zip(NODE_IDS) {
            zeroed.push(zeroed_after(node, stuck_ns, id));
        }
        report(&format!(
            "stuck valve on node id 1 at {STUCK_AFTER_S} s of node time: ehsd {} (then {}; exit \
             {status}); Disabled sent to node id 1 {:.3} ms and to node id 2 {:.3} ms after the \
             valve stuck; both currents zero from then to the end; {}",
            describe(&tripped),
            describe(&after),
            diff_ms(zeroed[0], stuck_ns),
            diff_ms(zeroed[1], stuck_ns),
            node_load(&nodes[0])
        ));
        Ok(())
    });
}

/// An error unless ehsd drove node 1's valve when it stuck: its last command
/// before was Active with a current, applied at the last sensor tick before
/// (ehsd never re-energises by itself, so it had not stopped before: else the
/// run tripped on something else, before the moment under test).
fn driven_when_stuck(node: &NodeView, stuck_ns: u64) -> Result<(), String> {
    let command = node.commands().take_while(|(at, _)| *at < stuck_ns).last();
    let tick = node.rows.iter().rev().find(|r| r.at_ns < stuck_ns);
    match (command, tick) {
        (Some((_, c)), Some(r))
            if c.mode == ValveMode::Active && c.current_a != 0.0 && r.current_a != 0.0 =>
        {
            Ok(())
        }
        (command, tick) => Err(format!(
            "ehsd was not driving node id 1 when its valve stuck (last command before: \
             {command:?}, last sensor tick: {tick:?})"
        )),
    }
}

/// The tripped status: `left` stopped by its own fault (the estimator's
/// E204, or a tracking or limit trip), `right` by the other joint's stop
/// (E501 or E502).
fn check_joint_faults(status: &Value) {
    let joints = status["joints"].as_array().expect("status joints");
    let code = |name: &str| {
        joints
            .iter()
            .find(|j| j["name"] == name)
            .and_then(|j| j["fault"]["code"].as_u64())
            .unwrap_or_else(|| panic!("no fault on joint {name}: {status}"))
    };
    let left = code("left");
    assert!(
        matches!(left, 203 | 204 | 301..=304),
        "left tripped with E{left}, not on its motion: {status}"
    );
    let right = code("right");
    assert!(
        matches!(right, 501 | 502),
        "right stopped with E{right}, not by the other joint's stop: {status}"
    );
}

/// The time of the first Disabled command the node received after the valve
/// stuck; panics unless the current is zero at every sensor tick from then
/// to the end of its trace.
fn zeroed_after(node: &NodeView, stuck_ns: u64, id: u8) -> u64 {
    let (at, _) = node
        .commands()
        .find(|(at, c)| *at >= stuck_ns && c.mode == ValveMode::Disabled)
        .unwrap_or_else(|| panic!("node id {id}: no Disabled command after the valve stuck"));
    let rows: Vec<_> = node
        .rows
        .iter()
        .filter(|r| r.at_ns > at + MATCH_NS)
        .collect();
    assert!(
        rows.len() > 20,
        "node id {id}: {} sensor ticks after the stop",
        rows.len()
    );
    // The peak since the previous tick counts from the second tick on.
    for (i, r) in rows.iter().enumerate() {
        assert!(
            r.current_a == 0.0 && (i == 0 || r.peak_current_a == 0.0),
            "node id {id}: current {:.3} ms after the stop: {r:?}",
            diff_ms(r.at_ns, at)
        );
    }
    at
}
