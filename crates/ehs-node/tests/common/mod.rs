//! What the node's tests share: a simulated clock on which the loop can be made late.

#![allow(dead_code)]

use std::cell::Cell;

use ehs_rt::{Clock, SimulatedClock};
use nix::errno::Errno;

/// Simulated time that a loop sleeps on, which stalls `stall_ns` at every
/// `every`-th sleep (the process was preempted): the timer then skips the deadlines
/// that passed.
pub struct StallingClock {
    pub time: SimulatedClock,
    every: u64,
    stall_ns: u64,
    sleeps: Cell<u64>,
}

impl StallingClock {
    /// Stalls `stall_ns` at every `every`-th sleep (0: never).
    pub fn new(every: u64, stall_ns: u64) -> Self {
        Self {
            time: SimulatedClock::new(0),
            every,
            stall_ns,
            sleeps: Cell::new(0),
        }
    }
}

impl Clock for &StallingClock {
    fn now_ns(&self) -> Result<u64, Errno> {
        self.time.now_ns()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        let n = self.sleeps.get() + 1;
        self.sleeps.set(n);
        self.time.sleep_until_ns(deadline_ns)?;
        if self.every > 0 && n % self.every == 0 {
            self.time.advance_ns(self.stall_ns);
        }
        Ok(0)
    }
}
