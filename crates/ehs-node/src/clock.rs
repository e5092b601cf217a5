//! CLOCK_MONOTONIC time and absolute sleeps, and stopping on SIGINT/SIGTERM.

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nix::errno::Errno;
use nix::sys::signal::{SigSet, Signal};
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};

/// CLOCK_MONOTONIC now, as time since boot. Shared by every process on the
/// machine, so a trace written by one can be lined up with another's.
pub fn monotonic_now() -> Result<Duration, Errno> {
    clock_gettime(ClockId::CLOCK_MONOTONIC).map(Duration::from)
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline` (an absolute sleep, so
/// periods do not drift); returns at once if it has passed.
pub fn sleep_until(deadline: Duration) -> Result<(), Errno> {
    let target = deadline.into();
    loop {
        match clock_nanosleep(
            ClockId::CLOCK_MONOTONIC,
            ClockNanosleepFlags::TIMER_ABSTIME,
            &target,
        ) {
            Ok(_) => return Ok(()),
            Err(Errno::EINTR) => continue,
            Err(errno) => return Err(errno),
        }
    }
}

/// A fixed-period loop timer on absolute deadlines, counting late wake-ups.
#[derive(Clone, Debug)]
pub struct Ticker {
    start: Duration,
    period: Duration,
    ticks: u64,
    simulated: bool,
    late: u64,
    max_late: Duration,
}

impl Ticker {
    /// A real-time ticker whose first tick is now.
    pub fn realtime(period: Duration) -> Result<Self, Errno> {
        Ok(Self::new(monotonic_now()?, period, false))
    }

    /// A ticker that never sleeps: tick `k` is at `k * period` (faster than
    /// real time, deterministic).
    pub fn simulated(period: Duration) -> Self {
        Self::new(Duration::ZERO, period, true)
    }

    fn new(start: Duration, period: Duration, simulated: bool) -> Self {
        Self {
            start,
            period,
            ticks: 0,
            simulated,
            late: 0,
            max_late: Duration::ZERO,
        }
    }

    /// Waits for the next tick and returns its time: the clock reading after
    /// the wake-up (real time) or the tick's nominal time (simulated).
    pub fn tick(&mut self) -> Result<Duration, Errno> {
        self.tick_nominal().map(|(_, now)| now)
    }

    /// As [`tick`](Self::tick), also returning the tick's nominal time
    /// (start + ticks x period), which never jumps after a late wake-up.
    pub fn tick_nominal(&mut self) -> Result<(Duration, Duration), Errno> {
        let offset_ns = (self.period.as_nanos() as u64).saturating_mul(self.ticks);
        let deadline = self.start + Duration::from_nanos(offset_ns);
        self.ticks += 1;
        if self.simulated {
            return Ok((deadline, deadline));
        }
        sleep_until(deadline)?;
        let now = monotonic_now()?;
        let late = now.saturating_sub(deadline);
        self.max_late = self.max_late.max(late);
        if late > self.period {
            self.late += 1;
        }
        Ok((deadline, now))
    }

    /// Ticks so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Time of the first tick.
    pub fn start(&self) -> Duration {
        self.start
    }

    /// Ticks that woke more than one period after their deadline.
    pub fn late_ticks(&self) -> u64 {
        self.late
    }

    /// The largest wake-up delay seen.
    pub fn max_late(&self) -> Duration {
        self.max_late
    }
}

/// Blocks SIGINT and SIGTERM in this thread (and so in every thread it
/// spawns afterwards: call it first) and returns a flag that a dedicated
/// thread sets when one arrives. The real-time loop only reads the flag.
pub fn stop_on_signals() -> io::Result<Arc<AtomicBool>> {
    let mut signals = SigSet::empty();
    signals.add(Signal::SIGINT);
    signals.add(Signal::SIGTERM);
    signals.thread_block().map_err(io::Error::from)?;
    let flag = Arc::new(AtomicBool::new(false));
    let raised = Arc::clone(&flag);
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            if signals.wait().is_ok() {
                raised.store(true, Ordering::Release);
            }
        })?;
    Ok(flag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulated_ticks_are_exact_multiples() {
        let mut t = Ticker::simulated(Duration::from_micros(100));
        let ticks: Vec<Duration> = (0..4).map(|_| t.tick().expect("no clock")).collect();
        assert_eq!(ticks, [0, 100, 200, 300].map(Duration::from_micros));
        let (nominal, now) = t.tick_nominal().expect("no clock");
        assert_eq!(
            (nominal, now),
            (Duration::from_micros(400), Duration::from_micros(400))
        );
        assert_eq!(t.ticks(), 5);
        assert_eq!(t.late_ticks(), 0);
    }

    #[test]
    fn realtime_ticks_never_come_early() {
        let period = Duration::from_millis(2);
        let mut t = Ticker::realtime(period).expect("clock");
        let start = t.start();
        for k in 0..5u32 {
            let (nominal, now) = t.tick_nominal().expect("clock");
            assert_eq!(nominal, start + period * k);
            assert!(now >= nominal, "tick {k} at {now:?}");
        }
        assert!(monotonic_now().expect("clock") >= start + period * 4);
    }

    #[test]
    fn sleeping_until_a_past_time_returns_at_once() {
        let before = monotonic_now().expect("clock");
        sleep_until(before.saturating_sub(Duration::from_secs(1))).expect("sleep");
        assert!(monotonic_now().expect("clock") >= before);
    }
}
