//! Nonlinear model of the rotary electrohydraulic hip actuator of the SMC-SP paper, with
//! the corrections of `docs/model.md`: states theta, omega, P_L (and optionally the spool
//! opening), RK4 integration with a fixed substep, and the dead time on the measured
//! output as a fixed ring buffer; and how a joint's actuator is mounted ([`Mounting`]: the
//! sensor's raw angle and the joint's). SI units throughout.

mod dead_time;
mod mounting;
mod params;
mod plant;

pub use dead_time::{DeadTime, FractionalDeadTime, samples_for};
pub use mounting::Mounting;
pub use params::{Derived, Invalid, PlantParams, check_positive, check_range};
pub use plant::{Plant, PlantState, StateVector, regularised_sqrt};

/// Chamber pressures P1, P2 (Pa) of a symmetric (eta = 1) actuator for load pressure
/// `pl_pa`, assuming the matched valve keeps P1 + P2 = Ps (tank at 0 Pa). For eta != 1
/// the same split is used, scaled so that P1 - eta*P2 = P_L.
pub fn chamber_pressures_pa(pl_pa: f64, ps_pa: f64, eta: f64) -> (f64, f64) {
    let p2 = (ps_pa - pl_pa) / (1.0 + eta);
    let p1 = pl_pa + eta * p2;
    (p1, p2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chamber_pressures_reproduce_the_load_pressure() {
        for &eta in &[1.0, 0.5, 1.3] {
            let (p1, p2) = chamber_pressures_pa(2.0e6, 10.0e6, eta);
            assert!((p1 - eta * p2 - 2.0e6).abs() < 1e-6);
        }
        let (p1, p2) = chamber_pressures_pa(0.0, 10.0e6, 1.0);
        assert_eq!((p1, p2), (5.0e6, 5.0e6));
    }
}
