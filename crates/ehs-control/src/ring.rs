//! A fixed ring of the latest values, read by age: power-of-two storage so that reading
//! costs a mask, not a division (the estimators read it dozens of times a period), and
//! every value stored twice so that any run of recent values is one contiguous slice.

/// The latest `max_age() + 1` values pushed, newest at age 0.
#[derive(Clone, Debug)]
pub struct Ring<T: Copy> {
    /// Each value at `i` and `i + len`.
    buf: Box<[T]>,
    mask: usize,
    head: usize,
}

impl<T: Copy> Ring<T> {
    /// Room for ages 0..=`max_age` (rounded up to a power of two), filled with `initial`.
    /// Allocates once, here.
    pub fn new(max_age: usize, initial: T) -> Self {
        let len = (max_age + 1).next_power_of_two();
        Self {
            buf: vec![initial; 2 * len].into_boxed_slice(),
            mask: len - 1,
            head: 0,
        }
    }

    /// Stores the newest value (age 0).
    pub fn push(&mut self, x: T) {
        self.head = (self.head + 1) & self.mask;
        self.buf[self.head] = x;
        self.buf[self.head + self.mask + 1] = x;
    }

    /// The value pushed `age` pushes ago (ages past the capacity wrap: callers stay
    /// within [`Self::max_age`]).
    pub fn ago(&self, age: usize) -> T {
        self.buf[self.head.wrapping_sub(age) & self.mask]
    }

    /// The values of ages `from_age .. from_age + count`, oldest first, as one slice
    /// (`from_age + count` at most the capacity, `max_age + 1` rounded up to a power of
    /// two).
    pub fn recent(&self, from_age: usize, count: usize) -> &[T] {
        let end = self.head + self.mask + 1 - from_age;
        &self.buf[end + 1 - count..=end]
    }

    /// Sets every value to `x`.
    pub fn fill(&mut self, x: T) {
        self.buf.fill(x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_back_by_age() {
        let mut r = Ring::new(4, -1.0);
        for k in 0..20 {
            r.push(f64::from(k));
        }
        for age in 0..=7 {
            assert_eq!(r.ago(age), 19.0 - age as f64);
        }
        assert_eq!(r.recent(2, 3), &[15.0, 16.0, 17.0]);
        assert_eq!(
            r.recent(0, 8),
            &[12.0, 13.0, 14.0, 15.0, 16.0, 17.0, 18.0, 19.0]
        );
        r.fill(3.0);
        assert_eq!(r.ago(5), 3.0);
    }
}
