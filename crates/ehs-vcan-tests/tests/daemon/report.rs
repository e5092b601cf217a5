//! One measurement per test, and reporting what it measured.

use std::io::Write as _;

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

/// Runs the measurement once; it checks (asserts) everything it measured. An
/// `Err` says that the run never reached the moment under test (ehsd faulted,
/// or the node's deadman had tripped, before the signal): the test fails with
/// that reason. Nothing is repeated: a run the environment spoiled is a failure
/// to look into, not a pass.
pub(crate) fn measure(what: &str, measurement: impl FnOnce() -> Result<(), String>) {
    if let Err(reason) = measurement() {
        panic!(
            "{what}: the run did not reach the signal as set up, nothing was measured: {reason}"
        );
    }
}
