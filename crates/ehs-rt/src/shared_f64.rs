//! A wait-free shared `f64`, for a value one thread publishes and another reads at its
//! own pace without a lock (the simulated joint's true angle, read by the control loop
//! into its record).

use std::sync::atomic::{AtomicU64, Ordering};

/// An `f64` behind an atomic: [`store`](Self::store) and [`load`](Self::load) never
/// block, lock or allocate. Starts as NaN (nothing published yet).
#[derive(Debug)]
pub struct SharedF64(AtomicU64);

impl SharedF64 {
    /// Holding `value`.
    pub const fn new(value: f64) -> Self {
        Self(AtomicU64::new(value.to_bits()))
    }

    /// The value last stored.
    pub fn load(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Acquire))
    }

    /// Publishes `value`.
    pub fn store(&self, value: f64) {
        self.0.store(value.to_bits(), Ordering::Release);
    }
}

impl Default for SharedF64 {
    fn default() -> Self {
        Self::new(f64::NAN)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_holds_what_was_stored_and_nan_before() {
        let v = SharedF64::default();
        assert!(v.load().is_nan());
        v.store(-0.25);
        assert_eq!(v.load(), -0.25);
        v.store(f64::INFINITY);
        assert_eq!(v.load(), f64::INFINITY);
    }
}
