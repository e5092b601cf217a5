//! The periodic wake-up of the control thread: absolute-deadline sleeps on
//! `CLOCK_MONOTONIC`, wake-up latency and execution time per cycle, overrun detection.

use nix::errno::Errno;
use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};

const NS_PER_S: u64 = 1_000_000_000;

/// A clock the periodic timer reads and sleeps on.
///
/// [`MonotonicClock`] is the real one; [`crate::SimulatedClock`] is simulated time that
/// sleeps advance at once (lock-step simulation, deterministic tests).
pub trait Clock {
    /// The current time in ns since the clock's fixed origin.
    fn now_ns(&self) -> Result<u64, Errno>;

    /// Sleeps until `deadline_ns` (returns at once if it has passed). A sleep
    /// interrupted by a signal handler is resumed to the same deadline; returns how
    /// many times that happened.
    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno>;
}

/// `CLOCK_MONOTONIC` with absolute `clock_nanosleep(TIMER_ABSTIME)` sleeps.
///
/// Neither call allocates; reading the clock goes through the vDSO.
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> Result<u64, Errno> {
        let now = clock_gettime(ClockId::CLOCK_MONOTONIC)?;
        // CLOCK_MONOTONIC is never negative.
        Ok(now.tv_sec() as u64 * NS_PER_S + now.tv_nsec() as u64)
    }

    fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
        // A deadline already passed costs a clock read, not a trip through the
        // scheduler (an expired absolute sleep may still yield the CPU).
        if deadline_ns <= self.now_ns()? {
            return Ok(0);
        }
        let deadline = TimeSpec::new(
            (deadline_ns / NS_PER_S) as libc::time_t,
            (deadline_ns % NS_PER_S) as libc::c_long,
        );
        let mut interruptions = 0u32;
        loop {
            match clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &deadline,
            ) {
                Ok(_) => return Ok(interruptions),
                // The deadline is absolute: sleeping again to it loses nothing.
                Err(Errno::EINTR) => interruptions = interruptions.saturating_add(1),
                Err(e) => return Err(e),
            }
        }
    }
}

/// One wake-up of a [`PeriodicTimer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wake {
    /// The deadline slept to, ns on the timer's clock.
    pub deadline_ns: u64,
    /// When the thread ran again, ns on the timer's clock.
    pub woke_ns: u64,
    /// Wake-up latency: `woke_ns - deadline_ns`.
    pub latency_ns: u64,
    /// Execution time of the previous cycle: from its wake-up to this `wait()` call
    /// (for the first wake: from [`PeriodicTimer::start`]).
    pub exec_ns: u64,
    /// Deadlines skipped because the previous cycle ended after them; 0: on time.
    pub missed_periods: u32,
}

impl Wake {
    /// Whether the previous cycle overran (ended after the deadline that followed it).
    pub fn overrun(&self) -> bool {
        self.missed_periods > 0
    }
}

/// A fixed-rate schedule of absolute deadlines `start + k * period`.
///
/// Call [`PeriodicTimer::wait`] at the end of every cycle's work. If the work ended
/// after the next deadline (an overrun), the deadlines that already passed are skipped
/// and counted, and the thread sleeps to the first deadline at or after the end of the
/// work: the schedule keeps its phase and never bursts to catch up. Allocation-free.
#[derive(Debug)]
pub struct PeriodicTimer<C: Clock = MonotonicClock> {
    clock: C,
    period_ns: u64,
    next_deadline_ns: u64,
    last_wake_ns: u64,
    interruptions: u64,
}

impl PeriodicTimer<MonotonicClock> {
    /// Starts a schedule on `CLOCK_MONOTONIC` whose first deadline is one period from now.
    pub fn start(period_ns: u64) -> Result<Self, Errno> {
        Self::with_clock(MonotonicClock, period_ns)
    }
}

impl<C: Clock> PeriodicTimer<C> {
    /// Starts a schedule on `clock` whose first deadline is one period from now.
    /// A zero period is `EINVAL`.
    pub fn with_clock(clock: C, period_ns: u64) -> Result<Self, Errno> {
        if period_ns == 0 {
            return Err(Errno::EINVAL);
        }
        let now = clock.now_ns()?;
        Ok(Self {
            clock,
            period_ns,
            next_deadline_ns: now + period_ns,
            last_wake_ns: now,
            interruptions: 0,
        })
    }

    /// Ends the current cycle: detects an overrun, sleeps to the next deadline and
    /// returns the wake-up's timing.
    pub fn wait(&mut self) -> Result<Wake, Errno> {
        let end_ns = self.clock.now_ns()?;
        let exec_ns = end_ns.saturating_sub(self.last_wake_ns);
        let mut missed = 0u64;
        if end_ns > self.next_deadline_ns {
            missed = (end_ns - self.next_deadline_ns).div_ceil(self.period_ns);
            self.next_deadline_ns += missed * self.period_ns;
        }
        let deadline_ns = self.next_deadline_ns;
        let interrupted = self.clock.sleep_until_ns(deadline_ns)?;
        self.interruptions += u64::from(interrupted);
        let woke_ns = self.clock.now_ns()?;
        self.last_wake_ns = woke_ns;
        self.next_deadline_ns = deadline_ns + self.period_ns;
        Ok(Wake {
            deadline_ns,
            woke_ns,
            latency_ns: woke_ns.saturating_sub(deadline_ns),
            exec_ns,
            missed_periods: u32::try_from(missed).unwrap_or(u32::MAX),
        })
    }

    /// Time since the last wake-up (or since start), ns: the current cycle's
    /// execution time so far.
    pub fn since_wake_ns(&self) -> Result<u64, Errno> {
        Ok(self.clock.now_ns()?.saturating_sub(self.last_wake_ns))
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline the next [`PeriodicTimer::wait`] sleeps to if the cycle ends in time.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_deadline_ns
    }

    /// How many sleeps a signal interrupted (each was resumed to its deadline).
    pub fn interruptions(&self) -> u64 {
        self.interruptions
    }

    /// The clock the timer reads and sleeps on (e.g. for a sleep within the period).
    pub fn clock(&self) -> &C {
        &self.clock
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SimulatedClock;

    /// Simulated time that advances only by `work` and by sleeping, plus a fixed
    /// wake-up latency after every sleep.
    struct SimClock {
        time: SimulatedClock,
        wake_latency_ns: u64,
    }

    impl SimClock {
        fn new(start_ns: u64, wake_latency_ns: u64) -> Self {
            Self {
                time: SimulatedClock::new(start_ns),
                wake_latency_ns,
            }
        }

        fn work(&self, ns: u64) {
            self.time.advance_ns(ns);
        }
    }

    impl Clock for &SimClock {
        fn now_ns(&self) -> Result<u64, Errno> {
            self.time.now_ns()
        }

        fn sleep_until_ns(&self, deadline_ns: u64) -> Result<u32, Errno> {
            let woke = self.time.ns().max(deadline_ns) + self.wake_latency_ns;
            self.time.sleep_until_ns(woke)
        }
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn on_time_cycles_follow_the_grid() {
        let clock = SimClock::new(5 * MS, 7_000);
        let mut timer = PeriodicTimer::with_clock(&clock, MS).unwrap();
        for k in 1..=5u64 {
            clock.work(300_000);
            let w = timer.wait().unwrap();
            assert_eq!(w.deadline_ns, 5 * MS + k * MS);
            assert_eq!(w.latency_ns, 7_000);
            assert_eq!(w.missed_periods, 0);
            assert!(!w.overrun());
            // The first cycle is measured from start, the others from their wake-up.
            assert_eq!(w.exec_ns, 300_000);
        }
    }

    #[test]
    fn overrun_skips_missed_deadlines_and_keeps_the_phase() {
        let clock = SimClock::new(0, 0);
        let mut timer = PeriodicTimer::with_clock(&clock, 2 * MS).unwrap();
        let w = timer.wait().unwrap();
        assert_eq!((w.deadline_ns, w.missed_periods), (2 * MS, 0));
        // 5 ms of work from the wake at 2 ms ends at 7 ms: the deadlines at 4 and 6 ms
        // are missed; the next wake is at 8 ms.
        clock.work(5 * MS);
        let w = timer.wait().unwrap();
        assert_eq!(w.missed_periods, 2);
        assert!(w.overrun());
        assert_eq!(w.deadline_ns, 8 * MS);
        assert_eq!(w.exec_ns, 5 * MS);
        // Back on time: the grid continues at 10 ms.
        clock.work(MS);
        let w = timer.wait().unwrap();
        assert_eq!((w.deadline_ns, w.missed_periods), (10 * MS, 0));
    }

    #[test]
    fn work_ending_exactly_on_the_deadline_is_on_time() {
        let clock = SimClock::new(0, 0);
        let mut timer = PeriodicTimer::with_clock(&clock, MS).unwrap();
        timer.wait().unwrap();
        clock.work(MS);
        let w = timer.wait().unwrap();
        assert_eq!(
            (w.deadline_ns, w.missed_periods, w.latency_ns),
            (2 * MS, 0, 0)
        );
        clock.work(MS + 1);
        let w = timer.wait().unwrap();
        assert_eq!((w.deadline_ns, w.missed_periods), (4 * MS, 1));
    }

    #[test]
    fn a_late_wake_up_shows_as_latency_then_as_an_overrun() {
        let clock = SimClock::new(0, 1_500_000);
        let mut timer = PeriodicTimer::with_clock(&clock, MS).unwrap();
        let w = timer.wait().unwrap();
        assert_eq!((w.latency_ns, w.missed_periods), (1_500_000, 0));
        // Woke at 2.5 ms, past the next deadline (2 ms): overrun without any work.
        let w = timer.wait().unwrap();
        assert_eq!((w.deadline_ns, w.missed_periods), (3 * MS, 1));
    }

    #[test]
    fn since_wake_measures_the_current_cycle() {
        let clock = SimClock::new(0, 0);
        let mut timer = PeriodicTimer::with_clock(&clock, MS).unwrap();
        timer.wait().unwrap();
        clock.work(250_000);
        assert_eq!(timer.since_wake_ns().unwrap(), 250_000);
        assert_eq!(timer.next_deadline_ns(), 2 * MS);
        assert_eq!(timer.period_ns(), MS);
    }

    #[test]
    fn zero_period_is_rejected() {
        assert_eq!(
            PeriodicTimer::with_clock(MonotonicClock, 0).unwrap_err(),
            Errno::EINVAL
        );
    }

    #[test]
    fn monotonic_clock_sleeps_to_an_absolute_deadline() {
        let clock = MonotonicClock;
        let deadline = clock.now_ns().unwrap() + 2 * MS;
        assert_eq!(clock.sleep_until_ns(deadline).unwrap(), 0);
        assert!(clock.now_ns().unwrap() >= deadline);
        // A deadline in the past returns at once.
        assert_eq!(clock.sleep_until_ns(1).unwrap(), 0);
    }
}
