//! Transport delays as fixed ring buffers: a whole number of samples ([`DeadTime`]), or
//! any length with linear interpolation between samples ([`FractionalDeadTime`]).

use crate::PlantState;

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

/// Delays sampled plant states by any time, not only whole samples, and a time that
/// may change while it runs (a rig's transport delay is neither whole periods nor
/// fixed): the output is the input the delay ago, interpolated linearly between the
/// two samples around it. A whole-sample delay gives exactly what [`DeadTime`] gives.
/// Allocates once, at construction.
#[derive(Clone, Debug)]
pub struct FractionalDeadTime {
    /// The last `buf.len()` inputs; `head` is the newest.
    buf: Box<[PlantState]>,
    head: usize,
    /// The delay, samples.
    samples: f64,
    period_s: f64,
}

impl FractionalDeadTime {
    /// A delay of `delay_s >= 0` at sample period `period_s > 0`, primed with `initial`.
    pub fn new(delay_s: f64, period_s: f64, initial: PlantState) -> Self {
        Self::with_room(delay_s, delay_s, period_s, initial)
    }

    /// As [`Self::new`], with room for delays up to `max_delay_s` (for
    /// [`Self::set_delay_s`]).
    pub fn with_room(delay_s: f64, max_delay_s: f64, period_s: f64, initial: PlantState) -> Self {
        let room = samples_of(max_delay_s.max(delay_s), period_s).ceil() as usize + 2;
        let mut d = Self {
            buf: vec![initial; room].into_boxed_slice(),
            head: 0,
            samples: 0.0,
            period_s,
        };
        d.set_delay_s(delay_s);
        d
    }

    /// Changes the delay (clamped to the room given at construction).
    pub fn set_delay_s(&mut self, delay_s: f64) {
        let s = samples_of(delay_s, self.period_s);
        // Within a billionth of a whole sample counts as whole (decimal delays such as
        // 0.1 s at 1 ms are not exact in binary).
        let near = s.round();
        let s = if (s - near).abs() < 1e-9 { near } else { s };
        self.samples = s.min((self.buf.len() - 2) as f64);
    }

    /// The delay, in samples (with its fraction).
    pub fn samples(&self) -> f64 {
        self.samples
    }

    /// Feeds the newest sample and returns the input `samples()` periods ago.
    pub fn push(&mut self, x: PlantState) -> PlantState {
        let n = self.buf.len();
        self.head = (self.head + 1) % n;
        self.buf[self.head] = x;
        let whole = self.samples.floor();
        let f = self.samples - whole;
        let at = |age: usize| self.buf[(self.head + n - age % n) % n];
        let newer = at(whole as usize);
        if f == 0.0 {
            return newer;
        }
        let older = at(whole as usize + 1);
        let lerp = |a: f64, b: f64| a + f * (b - a);
        PlantState {
            theta_rad: lerp(newer.theta_rad, older.theta_rad),
            omega_rad_s: lerp(newer.omega_rad_s, older.omega_rad_s),
            pl_pa: lerp(newer.pl_pa, older.pl_pa),
            xv_m: lerp(newer.xv_m, older.xv_m),
        }
    }
}

fn samples_of(delay_s: f64, period_s: f64) -> f64 {
    if delay_s.is_finite() && delay_s > 0.0 && period_s > 0.0 {
        delay_s / period_s
    } else {
        0.0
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

    fn at(theta: f64) -> PlantState {
        PlantState {
            theta_rad: theta,
            ..PlantState::default()
        }
    }

    #[test]
    fn a_changing_delay_reads_further_back() {
        let mut d = FractionalDeadTime::with_room(0.002, 0.005, 1e-3, at(0.0));
        for k in 0..20 {
            d.push(at(f64::from(k)));
        }
        d.set_delay_s(0.0045);
        assert!((d.push(at(20.0)).theta_rad - 15.5).abs() < 1e-12);
        d.set_delay_s(0.009);
        assert!((d.samples() - 5.0).abs() < 1e-12, "clamped to the room");
    }

    #[test]
    fn a_fractional_delay_interpolates_between_samples() {
        // A ramp of 1 per sample delayed by 2.25 samples reads 2.25 behind.
        let mut d = FractionalDeadTime::new(2.25e-3, 1e-3, at(0.0));
        assert!((d.samples() - 2.25).abs() < 1e-12);
        let mut last = 0.0;
        for k in 0..20 {
            last = d.push(at(f64::from(k))).theta_rad;
        }
        assert!((last - (19.0 - 2.25)).abs() < 1e-12, "{last}");
    }

    proptest! {
        #[test]
        fn a_whole_fractional_delay_is_the_whole_sample_delay(n in 0usize..150, xs in prop::collection::vec(-1e3f64..1e3, 0..300)) {
            let period = 1e-3;
            let mut whole = DeadTime::new(n, at(0.5));
            let mut frac = FractionalDeadTime::new(n as f64 * period, period, at(0.5));
            for &x in &xs {
                prop_assert_eq!(whole.push(at(x)), frac.push(at(x)));
            }
        }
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
