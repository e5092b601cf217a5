//! The server's time source, injected so that tests can drive its timeouts.

use std::time::Instant;

/// Where the server reads the time for its timeouts and telemetry schedule. The
/// server also wakes at least every 100 ms of real time to read it again, so a clock
/// moved forward by a test is seen within that.
pub trait Clock: Send + Sync {
    /// The present instant.
    fn now(&self) -> Instant;
}

/// The monotonic clock ([`Instant::now`]), the server's default.
#[derive(Clone, Copy, Debug, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Instant {
        Instant::now()
    }
}
