//! A transport delay of a whole number of samples, as a fixed ring buffer.

/// Delays a sampled signal by a fixed number of samples.
///
/// The buffer is allocated once at construction; `push` allocates nothing. Until the
/// buffer has filled, the output is the initial value it was created with (the signal is
/// assumed to have been at that value before t = 0).
#[derive(Clone, Debug)]
pub struct DeadTime<T: Copy> {
    buf: Box<[T]>,
    head: usize,
}

impl<T: Copy> DeadTime<T> {
    /// A delay of `samples` samples (0 passes the input straight through), primed with
    /// `initial`.
    pub fn new(samples: usize, initial: T) -> Self {
        Self {
            buf: vec![initial; samples].into_boxed_slice(),
            head: 0,
        }
    }

    /// A delay of `delay_s` at sample period `period_s`, rounded to whole samples.
    pub fn from_seconds(delay_s: f64, period_s: f64, initial: T) -> Self {
        Self::new(samples_for(delay_s, period_s), initial)
    }

    /// The delay in samples.
    pub fn samples(&self) -> usize {
        self.buf.len()
    }

    /// Feeds the newest sample and returns the one from `samples()` pushes ago.
    pub fn push(&mut self, x: T) -> T {
        if self.buf.is_empty() {
            return x;
        }
        let out = std::mem::replace(&mut self.buf[self.head], x);
        self.head += 1;
        if self.head == self.buf.len() {
            self.head = 0;
        }
        out
    }

    /// The sample that the next `push` will return.
    pub fn oldest(&self) -> Option<T> {
        self.buf.get(self.head).copied()
    }

    /// Fills the whole history with `x` (a re-seed after a stop).
    pub fn fill(&mut self, x: T) {
        self.buf.fill(x);
        self.head = 0;
    }
}

/// Whole samples in `delay_s` at period `period_s` (rounded to nearest).
pub fn samples_for(delay_s: f64, period_s: f64) -> usize {
    if delay_s <= 0.0 || period_s <= 0.0 || !delay_s.is_finite() {
        0
    } else {
        (delay_s / period_s).round() as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn zero_delay_passes_through() {
        let mut d = DeadTime::new(0, 0.0);
        assert_eq!(d.push(3.0), 3.0);
        assert_eq!(d.oldest(), None);
    }

    #[test]
    fn seconds_round_to_samples() {
        assert_eq!(samples_for(0.1, 1e-3), 100);
        assert_eq!(samples_for(0.05, 1e-3), 50);
        assert_eq!(samples_for(0.0, 1e-3), 0);
        assert_eq!(samples_for(f64::NAN, 1e-3), 0);
    }

    proptest! {
        #[test]
        fn output_is_input_delayed(n in 0usize..50, xs in prop::collection::vec(-1e6f64..1e6, 0..200)) {
            let mut d = DeadTime::new(n, -7.0);
            for (k, &x) in xs.iter().enumerate() {
                let y = d.push(x);
                let expect = if k >= n { xs[k - n] } else { -7.0 };
                prop_assert_eq!(y, expect);
            }
        }
    }
}
