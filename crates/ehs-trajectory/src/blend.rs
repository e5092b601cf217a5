//! Smooth start from the joint's current angle.

use crate::error::{angle_rad, at_least};
use crate::poly::to_sample;
use crate::{MIN_TRANSITION_S, RefSample, Shape, Trajectory, TrajectoryError, domain_time};

/// Starts at rest at `from_rad` and hands over to `inner` over `duration_s`:
/// `theta = (1 - w) * from + w * inner(t)` with the septic weight `w(t / duration)`, and the
/// derivatives by the product rule up to the third. `w` has three vanishing derivatives at
/// both ends, so the result keeps three continuous derivatives and equals `inner` exactly
/// from `duration_s` on. `inner` runs from `t = 0`, it is not delayed.
#[derive(Clone, Debug, PartialEq)]
pub struct Blend<T> {
    from_rad: f64,
    duration_s: f64,
    inv_duration_s: f64,
    inner: T,
}

impl<T: Trajectory> Blend<T> {
    /// Blend from `from_rad` (within ±120 deg) into `inner` over `duration_s >= 1 ms`.
    pub fn new(from_rad: f64, duration_s: f64, inner: T) -> Result<Self, TrajectoryError> {
        angle_rad("from_rad", from_rad)?;
        at_least("duration_s", duration_s, MIN_TRANSITION_S)?;
        Ok(Self {
            from_rad,
            duration_s,
            inv_duration_s: 1.0 / duration_s,
            inner,
        })
    }
}

impl<T: Trajectory> Trajectory for Blend<T> {
    fn sample(&self, t_s: f64) -> RefSample {
        let t_s = domain_time(t_s);
        blended(
            self.from_rad,
            self.inv_duration_s,
            self.inner.sample(t_s),
            t_s,
        )
    }

    /// The blend followed by the inner trajectory's own nominal duration.
    fn nominal_duration_s(&self) -> f64 {
        self.duration_s + self.inner.nominal_duration_s()
    }
}

/// The blend from `from_rad` over `1 / inv_duration_s` at `t_s >= 0`, where the inner
/// trajectory is `r`.
pub(crate) fn blended(from_rad: f64, inv_duration_s: f64, r: RefSample, t_s: f64) -> RefSample {
    let x = t_s * inv_duration_s;
    if x >= 1.0 {
        return r;
    }
    let w = to_sample(Shape::Septic.eval(x), 0.0, 1.0, inv_duration_s);
    // theta = from + w * g with g = inner - from; g's derivatives are inner's.
    let g = r.pos_rad - from_rad;
    RefSample {
        pos_rad: from_rad + w.pos_rad * g,
        vel_rad_s: w.vel_rad_s * g + w.pos_rad * r.vel_rad_s,
        acc_rad_s2: w.acc_rad_s2 * g + 2.0 * w.vel_rad_s * r.vel_rad_s + w.pos_rad * r.acc_rad_s2,
        jerk_rad_s3: w.jerk_rad_s3 * g
            + 3.0 * w.acc_rad_s2 * r.vel_rad_s
            + 3.0 * w.vel_rad_s * r.acc_rad_s2
            + w.pos_rad * r.jerk_rad_s3,
    }
}
