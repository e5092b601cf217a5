//! SIGSTOP of a running ehsd for 100 ms: the node's deadman zeroes the
//! current, and the resumed ehsd faults and never energises the valve again
//! by itself.

use std::time::Duration;

use ehs_protocol::{ValveCommand, ValveMode};
use nix::sys::signal::Signal;

use crate::clock::{diff_ms, mono_ns};
use crate::ehsd::{WATCH_CYCLES, current_ma, cycles, describe, latched};
use crate::energise::{black_box, energise};
use crate::node::node_load;
use crate::report::{measure, report};
use crate::setup::Setup;
use crate::trips::{check_trip, deadman_trip};
use crate::watch::Watch;

/// How long the SIGSTOP lasts after the node tripped: sensor periods of the
/// node's clock (100 ms at 1 kHz).
const STOPPED_PERIODS: usize = 100;

#[test]
fn sigstop_of_a_running_ehsd_for_100_ms_zeroes_the_current_and_ehsd_resumes_faulted() {
    let setup = Setup::new("sigstop");
    measure("SIGSTOP", || {
        let (plant, ehsd) = energise(&setup, "run")?;
        let mut watch = Watch::open(&setup.cfg);
        let stopped_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGSTOP).expect("signal ehsd");
        // Stopped until the node has tripped and run latched for
        // STOPPED_PERIODS of its sensor periods.
        watch.latched_sensor_frames(STOPPED_PERIODS, Duration::from_secs(10));
        let continued_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGCONT).expect("signal ehsd");
        // ehsd finds the gap (the node reports its deadman latched; the
        // missed deadlines are below this config's VM limit) and latches a
        // fault; it must not drive the valve again by itself.
        let resumed = ehsd
            .wait_for("faulted", Duration::from_secs(5), latched)
            .unwrap_or_else(|e| panic!("after SIGCONT: {e}\n{}", ehsd.proc.log_tail()));
        let watched = ehsd.run_cycles(&resumed, WATCH_CYCLES);
        let ctl = format!(
            "{}; ehsd {:.0} % of a CPU",
            ehsd.request_times(),
            ehsd.proc.cpu_share() * 100.0
        );
        let (exit, log) = ehsd.terminate();
        let node = plant.stop();
        let trip = deadman_trip(&node, stopped_ns, "SIGSTOP")
            .map_err(|e| format!("{e} [{}]", black_box(&setup)))?;
        let counted: Vec<(u64, ValveCommand, u8)> = node.counted_commands().collect();
        let last_counter = counted
            .iter()
            .rfind(|(at, _, _)| *at == trip.poll_ns)
            .map(|(_, _, counter)| *counter)
            .expect("the last command before the trip");
        let after: Vec<(u64, ValveCommand, u8)> = counted
            .into_iter()
            .filter(|(at, _, _)| *at > trip.trip_ns)
            .collect();
        // SIGSTOP may stop the control thread between computing a command and
        // sending it: that one command then goes out on SIGCONT as computed
        // before the stop (it is the very next one: the next alive counter).
        // Every command after it must be de-energising: ehsd's first cycle
        // after the gap sees the node's latched deadman (E104), or its
        // missed deadlines.
        let in_flight = after
            .first()
            .filter(|(_, c, counter)| {
                c.mode == ValveMode::Active && *counter == (last_counter + 1) & 0x0F
            })
            .copied();
        report(&format!(
            "SIGSTOP of ehsd for {:.3} ms (requests took {ctl}; {}): {}; after SIGCONT ehsd {}, \
             {} periods later {}; the node received {} commands from the resumed ehsd, the first \
             {:.3} ms after SIGCONT{}",
            diff_ms(continued_ns, stopped_ns),
            node_load(&node),
            trip.summary(),
            describe(&resumed),
            cycles(&watched) - cycles(&resumed),
            describe(&watched),
            after.len(),
            after
                .first()
                .map_or(f64::NAN, |(at, _, _)| diff_ms(*at, continued_ns)),
            in_flight.map_or(String::new(), |(_, c, counter)| format!(
                " (the first one was {:?} {:.6} A, alive counter {counter}, the one after the \
                 last before the stop ({:?} {:.6} A): in flight at the stop; the latched node \
                 ignored it)",
                c.mode, c.current_a, trip.last.mode, trip.last.current_a
            )),
        ));
        check_trip(&trip, &node, &setup, "SIGSTOP");
        assert!(
            trip.trip_ns < continued_ns,
            "the node tripped only {:.3} ms after SIGCONT",
            diff_ms(trip.trip_ns, continued_ns)
        );
        // Nothing while ehsd was stopped; then commands again, none
        // energising but the one in flight (and no fault reset: check_trip).
        for (i, (at, c, counter)) in after.iter().enumerate() {
            assert!(
                *at >= continued_ns,
                "a valve command {:.3} ms before SIGCONT, after the trip: {c:?}",
                diff_ms(continued_ns, *at)
            );
            assert!(
                (i == 0 && in_flight.is_some())
                    || (c.mode == ValveMode::Disabled && c.current_a == 0.0),
                "the resumed ehsd sent {c:?} (alive counter {counter}, the last before the stop \
                 {last_counter}) {:.3} ms after SIGCONT",
                diff_ms(*at, continued_ns)
            );
        }
        // One command per period: at least those of the watched periods.
        let watched_periods = cycles(&watched) - cycles(&resumed);
        assert!(
            after.len() as u64 >= watched_periods,
            "only {} valve commands from the resumed ehsd in its {watched_periods} periods",
            after.len()
        );
        assert!(
            latched(&watched),
            "ehsd after SIGCONT: {}",
            describe(&watched)
        );
        assert_eq!(
            watched["fault"], resumed["fault"],
            "the latched fault changed"
        );
        assert_eq!(current_ma(&watched), 0.0, "{}", describe(&watched));
        // A clean stop of a daemon with a latched fault: its own exit status, 3.
        assert_eq!(exit.code(), Some(3), "ehsd on SIGTERM: {exit}\n{log}");
        Ok(())
    });
}
