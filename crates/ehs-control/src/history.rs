//! The predictor's memory of its model's past states: a ring long enough for the
//! longest dead time it may be asked to compensate, read at any age up to that.

use ehs_model::PlantState;

use crate::ring::Ring;

/// The model's states, newest at age 0.
#[derive(Clone, Debug)]
pub struct StateHistory {
    ring: Ring<PlantState>,
    max_age: usize,
}

impl StateHistory {
    /// Room for ages 0..=`max_age`, primed with `initial`. Allocates once, here.
    pub fn new(max_age: usize, initial: PlantState) -> Self {
        Self {
            ring: Ring::new(max_age, initial),
            max_age,
        }
    }

    /// The oldest age that can be read.
    pub fn max_age(&self) -> usize {
        self.max_age
    }

    /// Stores the newest state (age 0).
    pub fn push(&mut self, x: PlantState) {
        self.ring.push(x);
    }

    /// The state pushed `age` pushes ago (clamped to [`Self::max_age`]).
    pub fn ago(&self, age: usize) -> PlantState {
        self.ring.ago(age.min(self.max_age))
    }

    /// Fills the whole history with `x` (a re-seed after a stop).
    pub fn fill(&mut self, x: PlantState) {
        self.ring.fill(x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(theta: f64) -> PlantState {
        PlantState {
            theta_rad: theta,
            ..PlantState::default()
        }
    }

    #[test]
    fn reads_any_age_up_to_its_capacity() {
        let mut h = StateHistory::new(5, at(-1.0));
        for k in 0..3 {
            h.push(at(f64::from(k)));
        }
        assert_eq!(h.ago(0).theta_rad, 2.0);
        assert_eq!(h.ago(2).theta_rad, 0.0);
        assert_eq!(h.ago(3).theta_rad, -1.0);
        for k in 3..20 {
            h.push(at(f64::from(k)));
        }
        assert_eq!(h.ago(5).theta_rad, 14.0);
        assert_eq!(h.ago(9).theta_rad, 14.0, "clamped to the oldest");
    }
}
