//! The node's watch on the controller's heartbeat, as a CANopen heartbeat
//! consumer: armed by the first usable controller heartbeat, it expires when
//! none followed for `[bus.timing] heartbeat_timeout_us`.

use std::time::Duration;

/// When the controller's newest usable heartbeat was polled, and how long
/// one may be missing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HeartbeatWatch {
    timeout: Duration,
    last: Option<Duration>,
}

impl HeartbeatWatch {
    /// A watch not armed yet, expiring `timeout` after each heartbeat.
    pub fn new(timeout: Duration) -> Self {
        Self {
            timeout,
            last: None,
        }
    }

    /// A usable controller heartbeat was polled at `now`.
    pub fn seen(&mut self, now: Duration) {
        self.last = Some(now);
    }

    /// Time since the newest heartbeat at `now`; `None` before the first.
    pub fn silent_for(&self, now: Duration) -> Option<Duration> {
        self.last.map(|at| now.saturating_sub(at))
    }

    /// Whether the heartbeat has been missing for the timeout at `now`
    /// (never before the first one).
    pub fn expired(&self, now: Duration) -> bool {
        self.silent_for(now).is_some_and(|d| d >= self.timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn expires_the_timeout_after_the_newest_heartbeat_and_not_before_the_first() {
        let mut watch = HeartbeatWatch::new(100 * MS);
        assert!(!watch.expired(10_000 * MS), "not armed");
        watch.seen(20 * MS);
        assert!(!watch.expired(119 * MS));
        assert!(watch.expired(120 * MS));
        watch.seen(125 * MS);
        assert!(!watch.expired(200 * MS));
        assert_eq!(watch.silent_for(200 * MS), Some(75 * MS));
    }
}
