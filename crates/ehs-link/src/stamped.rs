//! A received value with when and how it arrived.

use std::time::Duration;

use ehs_protocol::Classification;

/// A received value with its arrival time and sequence classification.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stamped<T> {
    /// The decoded value.
    pub value: T,
    /// The `now` of the poll that drained it (monotonic time).
    pub received_at: Duration,
    /// How its receiver classified it.
    pub class: Classification,
}

impl<T> Stamped<T> {
    pub(crate) fn new(value: T, received_at: Duration, class: Classification) -> Self {
        Self {
            value,
            received_at,
            class,
        }
    }
}
