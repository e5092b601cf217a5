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

/// Delays sampled plant states by any time, not only whole samples: the output is the
/// input `delay_s` ago, interpolated linearly between the two samples around it (a rig's
/// transport delay is not a whole number of control periods). A whole-sample delay gives
/// exactly what [`DeadTime`] gives. Allocates once, at construction.
#[derive(Clone, Debug)]
pub struct FractionalDeadTime {
    whole: DeadTime<PlantState>,
    /// Weight of the sample one period older than the whole-sample output, in [0, 1).
    fraction: f64,
    /// The whole-sample output of the previous push (one sample older than the next).
    older: PlantState,
}

impl FractionalDeadTime {
    /// A delay of `delay_s >= 0` at sample period `period_s > 0`, primed with `initial`.
    pub fn new(delay_s: f64, period_s: f64, initial: PlantState) -> Self {
        let samples = if delay_s.is_finite() && delay_s > 0.0 && period_s > 0.0 {
            delay_s / period_s
        } else {
            0.0
        };
        // Within a billionth of a whole sample counts as whole (decimal delays such as
        // 0.1 s at 1 ms are not exact in binary).
        let near = samples.round();
        let (whole, fraction) = if (samples - near).abs() < 1e-9 {
            (near, 0.0)
        } else {
            (samples.floor(), samples - samples.floor())
        };
        Self {
            whole: DeadTime::new(whole as usize, initial),
            fraction,
            older: initial,
        }
    }

    /// The delay, in samples (with its fraction).
    pub fn samples(&self) -> f64 {
        self.whole.samples() as f64 + self.fraction
    }

    /// Feeds the newest sample and returns the input `samples()` periods ago.
    pub fn push(&mut self, x: PlantState) -> PlantState {
        let newer = self.whole.push(x);
        let out = if self.fraction == 0.0 {
            newer
        } else {
            let f = self.fraction;
            let lerp = |a: f64, b: f64| a + f * (b - a);
            PlantState {
                theta_rad: lerp(newer.theta_rad, self.older.theta_rad),
                omega_rad_s: lerp(newer.omega_rad_s, self.older.omega_rad_s),
                pl_pa: lerp(newer.pl_pa, self.older.pl_pa),
                xv_m: lerp(newer.xv_m, self.older.xv_m),
            }
        };
        self.older = newer;
        out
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
