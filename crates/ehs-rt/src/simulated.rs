//! Simulated time: a [`Clock`] whose sleeps advance it at once, for a control loop in
//! lock-step with a simulated plant and for tests that drive a loop deterministically.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nix::errno::Errno;

use crate::timer::Clock;

/// Simulated time in ns, shared by all clones of the clock.
///
/// It moves only forward, and only when told: [`Clock::sleep_until_ns`] moves it to the
/// deadline at once (never blocks), [`SimulatedClock::advance_ns`] moves it by a
/// duration (work or a stall that a test wants the loop to see). Reading and moving it
/// are single atomic operations: no lock, no allocation.
#[derive(Clone, Debug, Default)]
pub struct SimulatedClock(Arc<AtomicU64>);

impl SimulatedClock {
    /// A clock at `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        Self(Arc::new(AtomicU64::new(start_ns)))
    }

    /// The time now, ns.
    pub fn ns(&self) -> u64 {
        self.0.load(Ordering::Acquire)
    }

    /// Moves the time forward by `ns`.
    pub fn advance_ns(&self, ns: u64) {
        self.0.fetch_add(ns, Ordering::AcqRel);
    }
}

impl Clock for SimulatedClock {
    fn now_ns(&self) -> Result<u64, Errno> {
        Ok(self.ns())
    }

    /// Moves the time to `deadline_ns` at once (a deadline in the past changes nothing).
    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        self.0.fetch_max(deadline_ns, Ordering::AcqRel);
        Ok(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeps_move_the_time_at_once_and_never_back() {
        let clock = SimulatedClock::new(5);
        let other = clock.clone();
        assert_eq!(clock.sleep_until_ns(1_000).unwrap(), 0);
        assert_eq!(other.now_ns().unwrap(), 1_000, "clones share the time");
        clock.sleep_until_ns(10).unwrap();
        assert_eq!(clock.ns(), 1_000, "a deadline in the past changes nothing");
        other.advance_ns(250);
        assert_eq!(clock.ns(), 1_250);
    }

    #[test]
    fn a_periodic_timer_on_simulated_time_follows_its_grid_exactly() {
        let clock = SimulatedClock::new(0);
        let mut timer = crate::PeriodicTimer::with_clock(clock.clone(), 1_000_000).unwrap();
        for k in 1..=3u64 {
            clock.advance_ns(200_000);
            let w = timer.wait().unwrap();
            assert_eq!(
                (w.deadline_ns, w.woke_ns, w.latency_ns),
                (k * 1_000_000, k * 1_000_000, 0)
            );
            assert_eq!((w.exec_ns, w.missed_periods), (200_000, 0));
        }
        // A simulated stall of 2.5 periods is an overrun like a real one: from the wake
        // at 3 ms to 5.5 ms, past the deadlines at 4 and 5 ms.
        clock.advance_ns(2_500_000);
        let w = timer.wait().unwrap();
        assert_eq!((w.missed_periods, w.deadline_ns), (2, 6_000_000));
    }
}
