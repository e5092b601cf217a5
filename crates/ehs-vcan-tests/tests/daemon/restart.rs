//! A restarted ehsd (after a SIGKILL) comes up disabled and never
//! energises the valve, nor clears the node's latch.

use std::time::Duration;

use ehs_protocol::{ValveCommand, ValveMode};
use nix::sys::signal::Signal;
use serde_json::Value;

use crate::clock::{diff_ms, mono_ns};
use crate::ehsd::{Ehsd, WATCH_CYCLES, current_ma, cycles, describe, state};
use crate::energise::{black_box, energise};
use crate::node::node_load;
use crate::report::{measure, report};
use crate::setup::Setup;
use crate::trips::{check_trip, deadman_trip};
use crate::watch::Watch;

/// Sensor periods the node runs latched after the kill before ehsd restarts.
const LATCHED_PERIODS: usize = 5;

#[test]
fn a_restarted_ehsd_comes_up_disabled_and_never_energises_the_valve() {
    let setup = Setup::new("restart");
    measure("restart", || {
        let tag = "run";
        let (plant, mut ehsd) = energise(&setup, tag)?;
        let mut watch = Watch::open(&setup.cfg);
        let killed_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGKILL).expect("signal ehsd");
        ehsd.proc.wait(Duration::from_secs(10)).expect("ehsd exits");
        drop(ehsd);
        // The restart comes after the node latched: the kill's trip is measured
        // on its own, the restarted ehsd finds the latch.
        watch.latched_sensor_frames(LATCHED_PERIODS, Duration::from_secs(10));
        // The same configuration, so the same bus and socket path (the
        // killed daemon left its socket file behind).
        let spawned_ns = mono_ns();
        let restarted = Ehsd::spawn(&setup, &format!("{tag}-restarted"));
        let first = restarted.status();
        let up_ns = mono_ns();
        let watched = restarted.run_cycles(&first, WATCH_CYCLES);
        let watched_ns = mono_ns();
        let (exit, log) = restarted.terminate();
        let node = plant.stop();

        // The restart, whatever the kill's measurement: disabled, no fault,
        // no current, the control loop running; from its start to the end
        // only disabled, zero-current commands on the bus (no Active
        // command, no fault reset that would clear the node's latch).
        for status in [&first, &watched] {
            assert_eq!(state(status), "disabled", "restarted ehsd: {status}");
            assert_eq!(status["fault"], Value::Null, "restarted ehsd: {status}");
            assert_eq!(current_ma(status), 0.0, "restarted ehsd: {status}");
        }
        let after: Vec<(u64, ValveCommand)> =
            node.commands().filter(|(at, _)| *at > spawned_ns).collect();
        for (at, c) in &after {
            assert!(
                c.mode == ValveMode::Disabled && c.current_a == 0.0,
                "the restarted ehsd sent {c:?} {:.3} ms after it answered",
                diff_ms(*at, up_ns)
            );
        }
        // One command per period: the node received at least those of every
        // period the restarted loop had run when it was last asked.
        assert!(
            after.len() as u64 >= cycles(&watched),
            "the node received {} valve commands from the restarted ehsd, which had run {} \
             periods: is it on the bus?",
            after.len(),
            cycles(&watched)
        );
        let watched_commands = after
            .iter()
            .filter(|(at, _)| (up_ns..=watched_ns).contains(at))
            .count();
        assert!(exit.success(), "ehsd on SIGTERM: {exit}\n{log}");

        // The kill itself, and the latch to the end.
        let trip = deadman_trip(&node, killed_ns, "SIGKILL")
            .map_err(|e| format!("{e} [{}]", black_box(&setup)))?;
        report(&format!(
            "restart ({}): the killed ehsd: {}; the restarted ehsd answered {:.3} ms after the \
             kill: {}, {:.0} ms and {} periods later {} ({} cycles); the node received {} \
             commands from it, {watched_commands} in those {:.0} ms, all Disabled with 0 A",
            node_load(&node),
            trip.summary(),
            diff_ms(up_ns, killed_ns),
            describe(&first),
            diff_ms(watched_ns, up_ns),
            cycles(&watched) - cycles(&first),
            describe(&watched),
            cycles(&watched),
            after.len(),
            diff_ms(watched_ns, up_ns),
        ));
        check_trip(&trip, &node, &setup, "SIGKILL");
        Ok(())
    });
}
