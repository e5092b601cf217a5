//! Repeated attempts at a measurement the VM may spoil, and reporting what
//! each measured.

use std::io::Write as _;

use crate::setup::DEADMAN_US;
use crate::trips::Trip;

/// Attempts per test; one spoiled by a VM stall before the signal is repeated.
const ATTEMPTS: usize = 4;

/// Prints a measurement so that it is in the run's log even when the test
/// passes (libtest shows a passing test's captured output nowhere): to the
/// captured output, and straight to standard output on a line of its own.
/// With one test thread libtest has printed `test NAME ... ` and prints the
/// outcome after the test, so that prefix is printed again after the line,
/// for the runner's parser to find `test NAME ... ok` intact.
pub(crate) fn report(line: &str) {
    println!("{line}");
    let thread = std::thread::current();
    let name = thread.name().unwrap_or("?");
    let mut out = std::io::stdout().lock();
    let _ = write!(out, "\n{line}\ntest {name} ... ");
    let _ = out.flush();
}

/// Runs `attempt` until it is not spoiled, at most [`ATTEMPTS`] times; each
/// attempt that is not spoiled checks (asserts) everything. A measurement
/// whose bound the node's lateness leaves above the deadman (it passes its
/// tolerance, which grows with that lateness) is repeated once for a
/// tighter one.
pub(crate) fn attempts(what: &str, mut attempt: impl FnMut(usize) -> Result<Trip, String>) {
    let mut spoiled = Vec::new();
    let mut loose = false;
    for n in 1..=ATTEMPTS {
        match attempt(n) {
            Ok(trip) if loose || trip.zeroed_ms() <= DEADMAN_US as f64 / 1e3 + 0.05 => return,
            Ok(trip) => {
                report(&format!(
                    "{what}: attempt {n} passed, with a bound of {:.3} ms that the node's \
                     lateness ({:.3} ms at the poll, {:.3} ms at the trip) leaves above the \
                     deadman; once more for a tighter measurement",
                    trip.zeroed_ms(),
                    trip.poll_late_ms,
                    trip.trip_late_ms
                ));
                loose = true;
            }
            Err(reason) => {
                report(&format!("{what}: attempt {n} spoiled by the VM: {reason}"));
                spoiled.push(format!("attempt {n}: {reason}"));
            }
        }
    }
    if loose {
        return;
    }
    panic!(
        "{what}: all {ATTEMPTS} attempts were spoiled (ehsd faulted, or the node's deadman had \
         tripped, before the signal):\n{}",
        spoiled.join("\n")
    );
}
