//! The server's time, read from the workspace's one clock trait (`ehs_rt::Clock`),
//! injected so that tests can drive its timeouts (a manual clock). The server also wakes
//! at least every 100 ms of real time to read it again, so a clock moved forward by a
//! test is seen within that.

use std::ops::Add;
use std::time::Duration;

pub use ehs_rt::{Clock, MonotonicClock as SystemClock};

/// The clock the server reads: any [`Clock`] that may be shared with its threads.
pub type ServerClock = dyn Clock + Send + Sync;

/// An instant on the server's clock: the time since the clock's origin. Differences
/// saturate at zero, as `std::time::Instant`'s do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Moment(Duration);

impl Moment {
    /// The clock's present instant (its origin if it cannot be read: a monotonic clock
    /// that fails to read is not something the server can act on, and an early time
    /// only makes its timeouts later, never sooner).
    pub fn now(clock: &ServerClock) -> Self {
        Self(Duration::from_nanos(clock.now_ns().unwrap_or(0)))
    }

    /// The time from `earlier` to this instant, zero if `earlier` is later.
    pub fn duration_since(self, earlier: Self) -> Duration {
        self.0.saturating_sub(earlier.0)
    }

    /// The same as [`Self::duration_since`] (named as `Instant`'s is).
    pub fn saturating_duration_since(self, earlier: Self) -> Duration {
        self.duration_since(earlier)
    }
}

impl Add<Duration> for Moment {
    type Output = Self;

    fn add(self, d: Duration) -> Self {
        Self(self.0.saturating_add(d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_saturate_and_additions_do_not_overflow() {
        let a = Moment(Duration::from_millis(5));
        let b = a + Duration::from_millis(3);
        assert_eq!(b.duration_since(a), Duration::from_millis(3));
        assert_eq!(a.duration_since(b), Duration::ZERO);
        assert_eq!(
            Moment(Duration::MAX) + Duration::from_secs(1),
            Moment(Duration::MAX)
        );
        assert!(Moment::now(&SystemClock) > Moment::default());
    }
}
