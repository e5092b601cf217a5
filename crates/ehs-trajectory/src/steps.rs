//! Multi-step positioning with shaped transitions.

use crate::demand::Demand;
use crate::error::{Invalid, angle_rad, at_least, positive};
use crate::limits::Peaks;
use crate::poly::to_sample;
use crate::{MIN_TRANSITION_S, RefSample, Shape, Trajectory, TrajectoryError, domain_time};

/// One positioning step: start moving at `time_s` towards `target_rad`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// When the move starts, s.
    pub time_s: f64,
    /// Where it goes, rad.
    pub target_rad: f64,
}

/// Piecewise-constant positioning: hold `initial_rad`, then at each step's time move to its
/// target over a fixed transition duration along a [`Shape`], and hold the target.
#[derive(Clone, Debug, PartialEq)]
pub struct Steps {
    initial_rad: f64,
    transitions: Vec<Transition>,
    inv_transition_s: f64,
    shape: Shape,
    duration_s: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Transition {
    start_s: f64,
    from_rad: f64,
    to_rad: f64,
}

impl Steps {
    /// Steps at the given times (each `>= 0`, targets within ±120 deg). A transition lasts
    /// `transition_s >= 1 ms` and must finish before the next step starts (touching is
    /// allowed); overlapping or unsorted steps are rejected. `settle_s >= 0` is the hold
    /// after the last transition counted in [`Trajectory::nominal_duration_s`].
    pub fn new(
        initial_rad: f64,
        steps: impl IntoIterator<Item = Step>,
        transition_s: f64,
        shape: Shape,
        settle_s: f64,
    ) -> Result<Self, TrajectoryError> {
        angle_rad("initial_rad", initial_rad)?;
        at_least("transition_s", transition_s, MIN_TRANSITION_S)?;
        at_least("settle_s", settle_s, 0.0)?;
        let mut transitions = Vec::new();
        let mut from_rad = initial_rad;
        let mut previous_end_s = 0.0;
        for (index, step) in steps.into_iter().enumerate() {
            let number = index + 1;
            let start_s = at_least("steps", step.time_s, 0.0).map_err(|e| {
                Invalid::new("steps", format!("step {number}: time_s {}", e.reason))
            })?;
            angle_rad("steps", step.target_rad).map_err(|e| {
                Invalid::new("steps", format!("step {number}: target_rad {}", e.reason))
            })?;
            if start_s < previous_end_s {
                return Err(TrajectoryError::StepsOverlap {
                    step: number,
                    start_s,
                    previous_end_s,
                });
            }
            transitions.push(Transition {
                start_s,
                from_rad,
                to_rad: step.target_rad,
            });
            from_rad = step.target_rad;
            previous_end_s = start_s + transition_s;
        }
        if transitions.is_empty() {
            return Err(Invalid::new("steps", "must contain at least one step").into());
        }
        let duration_s = previous_end_s + settle_s;
        if !duration_s.is_finite() {
            return Err(Invalid::new("steps", "end time overflows").into());
        }
        Ok(Self {
            initial_rad,
            transitions,
            inv_transition_s: 1.0 / transition_s,
            shape,
            duration_s,
        })
    }

    /// One step per target, `interval_s` apart, the first at `interval_s / 4`; requires
    /// `transition_s <= interval_s`. The nominal duration gives the last target a full
    /// interval too: `interval_s / 4 + n * interval_s`.
    pub fn evenly_spaced(
        initial_rad: f64,
        targets_rad: impl IntoIterator<Item = f64>,
        interval_s: f64,
        transition_s: f64,
        shape: Shape,
    ) -> Result<Self, TrajectoryError> {
        positive("interval_s", interval_s)?;
        if transition_s > interval_s {
            return Err(Invalid::new(
                "transition_s",
                format!("must be <= interval_s ({interval_s}), got {transition_s}"),
            )
            .into());
        }
        // Accumulate the start times so that touching transitions compare exactly equal.
        let mut time_s = interval_s / 4.0;
        let steps = targets_rad.into_iter().map(|target_rad| {
            let step = Step { time_s, target_rad };
            time_s += interval_s;
            step
        });
        Self::new(
            initial_rad,
            steps,
            transition_s,
            shape,
            interval_s - transition_s,
        )
    }
}

impl Steps {
    /// Exactly: the shapes are monotone, so the angles are the initial one and the
    /// targets; each transition of `delta` over `T` peaks at `s'max |delta| / T` in speed
    /// and `s''max |delta| / T^2` in acceleration ([`Shape`]), the k-th derivative at
    /// `s^(k)max |delta| / T^k`.
    pub(crate) fn demand(&self) -> Demand {
        let s = self.shape.derivative_peaks();
        let (xv, xa) = self.shape.peak_positions();
        let r = self.inv_transition_s;
        let mut peaks = Peaks::empty();
        peaks.include_angle(self.initial_rad);
        let mut largest_rad = 0.0_f64;
        for tr in &self.transitions {
            let delta = (tr.to_rad - tr.from_rad).abs();
            peaks.include_angle(tr.to_rad);
            peaks.include_velocity(delta * s[1] * r, tr.start_s + xv / r);
            peaks.include_acceleration(delta * s[2] * r * r, tr.start_s + xa / r);
            largest_rad = largest_rad.max(delta);
        }
        Demand {
            peaks,
            derivatives: [1, 2, 3, 4].map(|k| largest_rad * s[k] * r.powi(k as i32)),
        }
    }
}

impl Trajectory for Steps {
    fn sample(&self, t_s: f64) -> RefSample {
        let t_s = domain_time(t_s);
        let started = self.transitions.partition_point(|tr| tr.start_s <= t_s);
        let Some(current) = started.checked_sub(1).map(|i| &self.transitions[i]) else {
            return RefSample::at_rest(self.initial_rad);
        };
        let x = (t_s - current.start_s) * self.inv_transition_s;
        if x >= 1.0 {
            return RefSample::at_rest(current.to_rad);
        }
        to_sample(
            self.shape.eval(x),
            current.from_rad,
            current.to_rad - current.from_rad,
            self.inv_transition_s,
        )
    }

    fn nominal_duration_s(&self) -> f64 {
        self.duration_s
    }
}
