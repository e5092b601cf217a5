//! The replay fit: a model (`ehs_model::Plant`) driven open loop by the log's currents
//! over short windows, each started from the measured state, against the measured angle
//! and load pressure. The plant integrates (the angle drifts with any speed error), so
//! long open-loop replays compare drift, not models: the windows are re-anchored.

use ehs_model::{Plant, PlantParams, PlantState};

use super::log::{Log, Segment};

/// Length of one replay window, s.
pub const WINDOW_S: f64 = 0.5;
/// Half-width of the local line through the measured angle that gives a window's
/// initial speed, periods.
const SLOPE_HALF_WIDTH: usize = 10;

/// How far a model's replay strays from the measurements.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayError {
    /// RMS angle error over all windows, rad.
    pub angle_rms_rad: f64,
    /// RMS load-pressure error, Pa.
    pub pressure_rms_pa: f64,
    /// Largest angle error, rad.
    pub angle_max_rad: f64,
    /// Windows replayed.
    pub windows: usize,
}

/// Speed at `k` from the least-squares line through the angle at k-h..=k+h, rad/s.
fn speed_at(theta: &[f64], k: usize, h: usize, period_s: f64) -> f64 {
    let num: f64 = (1..=h)
        .map(|j| j as f64 * (theta[k + j] - theta[k - j]))
        .sum();
    let den: f64 = (1..=h).map(|j| 2.0 * (j * j) as f64).sum();
    num / (den * period_s)
}

/// Replays one window of `len` periods from `k0`; adds squared errors to `acc`.
fn window(
    seg: &Segment,
    plant: &PlantParams,
    (n, f): (usize, f64),
    (k0, len): (usize, usize),
    period_s: f64,
    acc: &mut (f64, f64, f64, usize),
) {
    let mut model = Plant::new(plant);
    model.set_state(PlantState {
        theta_rad: seg.theta_rad[k0],
        omega_rad_s: speed_at(&seg.theta_rad, k0, SLOPE_HALF_WIDTH, period_s),
        pl_pa: seg.pl_pa[k0],
        xv_m: 0.0,
    });
    for k in k0..k0 + len {
        let s = model.state();
        let e_theta = s.theta_rad - seg.theta_rad[k];
        let e_pl = s.pl_pa - seg.pl_pa[k];
        acc.0 += e_theta * e_theta;
        acc.1 += e_pl * e_pl;
        acc.2 = acc.2.max(e_theta.abs());
        acc.3 += 1;
        // Over measured period k the current applied n+1 periods earlier acts for the
        // first fraction f, the one n periods earlier for the rest.
        if f > 0.0 {
            model.advance(seg.current_a[k - n - 1], 0.0, f * period_s);
        }
        model.advance(seg.current_a[k - n], 0.0, (1.0 - f) * period_s);
    }
}

/// Replays `plant` with dead time `dead_time_s` (any value) over windows of
/// [`WINDOW_S`] that start at the periods `starts` gives for each segment; None if no
/// window fits.
pub fn replay(
    log: &Log,
    plant: &PlantParams,
    dead_time_s: f64,
    first: impl Fn(&Segment) -> usize,
) -> Option<ReplayError> {
    let periods = dead_time_s / log.period_s;
    let n = periods.floor() as usize;
    let f = periods - n as f64;
    let len = ((WINDOW_S / log.period_s).round() as usize).max(1);
    let mut acc = (0.0, 0.0, 0.0, 0usize);
    let mut windows = 0;
    for seg in &log.segments {
        let mut k0 = first(seg).max(n + 1).max(SLOPE_HALF_WIDTH);
        while k0 + len + SLOPE_HALF_WIDTH <= seg.len() {
            window(seg, plant, (n, f), (k0, len), log.period_s, &mut acc);
            windows += 1;
            k0 += len;
        }
    }
    (windows > 0).then(|| ReplayError {
        angle_rms_rad: (acc.0 / acc.3 as f64).sqrt(),
        pressure_rms_pa: (acc.1 / acc.3 as f64).sqrt(),
        angle_max_rad: acc.2,
        windows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::pressure::tests::open_loop_log;

    #[test]
    fn the_true_model_replays_its_own_log_and_a_wrong_one_does_not() {
        let plant = PlantParams {
            dead_time_s: 0.1037,
            Kv: 0.8 * 1.2827e-2,
            ..PlantParams::default()
        };
        let log = open_loop_log(&plant, 3.0);
        let start = |_: &Segment| 120;
        let own = replay(&log, &plant, plant.dead_time_s, start).unwrap();
        let nominal = PlantParams {
            dead_time_s: 0.1,
            ..PlantParams::default()
        };
        let other = replay(&log, &nominal, nominal.dead_time_s, start).unwrap();
        assert!(own.windows >= 4, "{own:?}");
        // What remains comes from each window's initial speed, a line through the
        // measured angle (it rings the hydraulic resonance).
        assert!(
            own.angle_rms_rad < 1e-4 && own.pressure_rms_pa < 2e4,
            "{own:?}"
        );
        assert!(
            other.angle_rms_rad > 20.0 * own.angle_rms_rad,
            "{other:?} vs {own:?}"
        );
    }
}
