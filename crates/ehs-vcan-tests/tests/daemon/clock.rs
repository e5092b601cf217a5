//! Times on CLOCK_MONOTONIC, the clock the node stamps its trace with.

use ehs_node::clock::monotonic_now;

/// CLOCK_MONOTONIC now, ns.
pub(crate) fn mono_ns() -> u64 {
    u64::try_from(monotonic_now().expect("clock").as_nanos()).expect("fits")
}

/// `ns` in ms.
pub(crate) fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// Signed difference `a - b`, ms.
pub(crate) fn diff_ms(a: u64, b: u64) -> f64 {
    (a as f64 - b as f64) / 1e6
}
