//! The dead time with the load-pressure equation's groups: a scan of whole-sample dead
//! times on the equation's residual (as `ehs-control`'s `delay_gain.rs` does online,
//! here in batch over the whole log), then the fraction between samples and the supply
//! pressure (Gauss-Newton) at the best one, then the groups the log determines.

use ehs_model::PlantParams;
use nalgebra::{DMatrix, DVector};

use super::estimate::{
    Estimate, MAX_DEAD_TIME_HALF_WIDTH_S, SYSTEMATIC_DEAD_TIME_S, with_systematic,
};
use super::log::Log;
use super::lsq::{self, Fit};
use super::pressure::{self, Point, Setup};
use super::progress::Progress;

/// Window of the load-pressure equation, s.
pub const WINDOW_S: f64 = 0.01;
/// Gauss-Newton steps on the supply pressure, at most.
const GAUSS_NEWTON_STEPS: usize = 12;
/// Gauss-Newton stops when the step is below this fraction of the supply pressure.
const GAUSS_NEWTON_TOLERANCE: f64 = 1e-5;
/// The supply pressure is searched within this factor of the config's either way.
const SUPPLY_RANGE: f64 = 3.0;
/// Rounds of moving the whole-sample dead time towards the fraction's side.
const FRACTION_ROUNDS: usize = 4;
/// Parameters of the full fit: c, Ctp, G, G f, dPs.
const P: usize = pressure::COLUMNS;

/// Whole-sample dead times scanned, periods.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanRange {
    /// Smallest candidate.
    pub n_min: usize,
    /// Largest candidate.
    pub n_max: usize,
}

impl ScanRange {
    /// Number of candidates.
    pub fn candidates(&self) -> usize {
        self.n_max.saturating_sub(self.n_min) + 1
    }
}

/// What the load-pressure equation gives.
#[derive(Clone, Debug, PartialEq)]
pub struct PressureResult {
    /// Dead time, s (95 % interval; whole samples plus the fraction).
    pub dead_time: Estimate,
    /// kh (Pa/m^3), Ctp (m^3/(s Pa)), flow gain G (m^3/(s A sqrt(Pa))), Ps (Pa).
    pub groups: [Estimate; 4],
    /// Residual sum of squares per scanned whole-sample dead time, rad^2.
    pub scan: Vec<(usize, f64)>,
    /// The whole-sample part of the dead time, periods.
    pub n: usize,
    /// The final fit.
    pub fit: Fit,
    /// The best whole-sample dead time is an end of the scanned range.
    pub at_scan_edge: bool,
}

/// The setup of the regression for `plant` and `range`.
pub fn setup(log: &Log, plant: &PlantParams, range: ScanRange) -> Setup {
    let d = plant.derived();
    Setup {
        a1r_m3_rad: d.a1r,
        cts: d.cts,
        laminar_band_pa: plant.laminar_band,
        window: ((WINDOW_S / log.period_s).round() as usize).max(1),
        history: range.n_max + 2,
        period_s: log.period_s,
    }
}

/// Residuals of every whole-sample candidate at the supply pressure `ps_pa`, with the
/// progress after each.
pub fn scan(
    log: &Log,
    setup: &Setup,
    range: ScanRange,
    ps_pa: f64,
    progress: &Progress,
) -> Vec<(usize, f64)> {
    let total = range.candidates();
    (range.n_min..=range.n_max)
        .enumerate()
        .filter_map(|(i, n)| {
            let r = pressure::rss(log, setup, n, ps_pa).map(|(rss, _)| (n, rss));
            progress.step("candidates", i + 1, total);
            r
        })
        .collect()
}

/// Announces scan `which` (1 or 2) at the supply `ps_pa`, `what` it is.
fn announce(progress: &Progress, which: usize, range: ScanRange, period_s: f64, ps_pa: f64) {
    let what = if which == 1 {
        "the config's"
    } else {
        "the refined"
    };
    progress.phase(&format!(
        "dead time: scan {which} of 2: the load-pressure residual at each of {} whole-period \
         dead times {:.0} .. {:.0} ms, at {what} supply {:.4} MPa",
        range.candidates(),
        range.n_min as f64 * period_s * 1e3,
        range.n_max as f64 * period_s * 1e3,
        ps_pa * 1e-6
    ));
}

/// Gauss-Newton on the supply pressure at the whole-sample dead time of `point`.
fn gauss_newton(log: &Log, setup: &Setup, ps_nominal: f64, mut point: Point) -> Option<Point> {
    let (phi, y) = pressure::regression(
        log,
        setup,
        &Point {
            gain: None,
            ..point
        },
    );
    let x = lsq::parameters(&phi, &y)?;
    point.gain = Some((x[2], x[3]));
    for _ in 0..GAUSS_NEWTON_STEPS {
        let (phi, y) = pressure::regression(log, setup, &point);
        let x = lsq::parameters(&phi, &y)?;
        let ps = (point.ps_pa + x[4]).clamp(ps_nominal / SUPPLY_RANGE, ps_nominal * SUPPLY_RANGE);
        let step = (ps - point.ps_pa).abs();
        point = Point {
            ps_pa: ps,
            gain: Some((x[2], x[3])),
            ..point
        };
        if step < GAUSS_NEWTON_TOLERANCE * ps_nominal {
            break;
        }
    }
    Some(point)
}

/// The fraction f = (G f)/G of `point`'s fit.
fn fraction(point: &Point) -> f64 {
    point.gain.map_or(0.0, |(g, gf)| gf / g)
}

/// From the whole-sample candidate `n0` and the supply `ps_pa`: the supply pressure,
/// and the whole part moved until the fraction lies in [0, 1).
fn refine(
    log: &Log,
    setup: &Setup,
    range: ScanRange,
    ps_nominal: f64,
    n0: usize,
    ps_pa: f64,
) -> Option<Point> {
    let mut point = Point {
        n: n0,
        ps_pa,
        gain: None,
    };
    for _ in 0..FRACTION_ROUNDS {
        point = gauss_newton(log, setup, ps_nominal, point)?;
        let f = fraction(&point);
        if !(0.0..1.0).contains(&f) && f.is_finite() {
            let n =
                (point.n as f64 + f.floor()).clamp(range.n_min as f64, range.n_max as f64) as usize;
            if n == point.n {
                break;
            }
            point = Point {
                n,
                gain: None,
                ..point
            };
        } else {
            break;
        }
    }
    match point.gain {
        Some(_) => Some(point),
        None => gauss_newton(log, setup, ps_nominal, point),
    }
}

/// The parametrisation with held groups (index 0: c, 1: Ctp, 4: the supply pressure's
/// step) at their nominal values.
fn parametrisation(held: [bool; 3], nominal: [f64; 2]) -> (DMatrix<f64>, DVector<f64>) {
    let hold = [held[0], held[1], false, false, held[2]];
    let free: Vec<usize> = (0..P).filter(|&i| !hold[i]).collect();
    let mut m = DMatrix::zeros(P, free.len());
    for (col, &i) in free.iter().enumerate() {
        m[(i, col)] = 1.0;
    }
    let mut x0 = DVector::zeros(P);
    for i in 0..2 {
        if hold[i] {
            x0[i] = nominal[i];
        }
    }
    (m, x0)
}

/// The groups of `fit` at `point`: kh, Ctp, G, Ps.
fn groups(fit: &Fit, point: &Point, plant: &PlantParams, held: [bool; 3]) -> [Estimate; 4] {
    let d = plant.derived();
    let c = fit.x[0];
    let kh = (1.0 / c, fit.half_width(0) / (c * c));
    let ps = (point.ps_pa + fit.x[4], fit.half_width(4));
    let held_note = || "not determined by the log (held at the config's value)".to_owned();
    let make = |i: usize, name, unit, est, nominal| {
        if i < 3 && held[i] {
            Estimate::held(name, unit, nominal, held_note())
        } else {
            Estimate::relative(name, unit, est, nominal, true)
        }
    };
    [
        make(0, "kh", "Pa/m^3", kh, d.kh),
        make(1, "Ctp", "m^3/(s Pa)", (fit.x[1], fit.half_width(1)), d.ctp),
        make(
            3,
            "G",
            "m^3/(s A Pa^.5)",
            (fit.x[2], fit.half_width(2)),
            d.flow_gain,
        ),
        make(2, "Ps", "Pa", ps, plant.Ps),
    ]
}

/// The dead time of `fit` at `point` (delta method on f = (G f)/G).
fn dead_time(fit: &Fit, point: &Point, period_s: f64, nominal_s: f64, edge: bool) -> Estimate {
    let (g, gf) = (fit.x[2], fit.x[3]);
    let f = gf / g;
    let grad = [-gf / (g * g), 1.0 / g];
    let var = grad[0] * grad[0] * fit.cov[(2, 2)]
        + 2.0 * grad[0] * grad[1] * fit.cov[(2, 3)]
        + grad[1] * grad[1] * fit.cov[(3, 3)];
    let value = (point.n as f64 + f) * period_s;
    let half_width = with_systematic(
        lsq::Z95 * var.max(0.0).sqrt() * period_s,
        SYSTEMATIC_DEAD_TIME_S,
    );
    let why_not = if g.is_nan() || g <= 0.0 {
        Some("the flow gain is not determined".to_owned())
    } else if edge {
        Some("at an end of the scanned range (widen --dead-time-max-s)".to_owned())
    } else if !(-0.05..=1.05).contains(&f) {
        Some(format!("fraction {f:.2} of a period outside [0, 1]"))
    } else if half_width.is_nan() || half_width > MAX_DEAD_TIME_HALF_WIDTH_S {
        Some(format!(
            "interval +-{:.2} ms wider than +-{:.2} ms",
            half_width * 1e3,
            MAX_DEAD_TIME_HALF_WIDTH_S * 1e3
        ))
    } else {
        None
    };
    Estimate {
        name: "dead time",
        unit: "s",
        value,
        half_width,
        nominal: nominal_s,
        determined: why_not.is_none(),
        why_not,
    }
}

/// Announces a refinement from candidate `n` at the supply `ps_pa`.
fn announce_refine(progress: &Progress, n: usize, period_s: f64) {
    progress.phase(&format!(
        "dead time: refining from {:.0} ms: Gauss-Newton on the supply (at most {} steps) and \
         the fraction between samples (at most {} rounds)",
        n as f64 * period_s * 1e3,
        GAUSS_NEWTON_STEPS,
        FRACTION_ROUNDS
    ));
}

/// Scans, refines and fits; a group the log does not determine is held at the config's
/// value and the rest refitted, the least determined first (at most four fits: each
/// holds one more of three groups). None if no window fits (the log is shorter than
/// the largest candidate dead time plus a window) or the least squares fail.
pub fn identify(
    log: &Log,
    plant: &PlantParams,
    range: ScanRange,
    progress: &Progress,
) -> Option<PressureResult> {
    let setup = setup(log, plant, range);
    let period_s = log.period_s;
    // Scan at the config's supply, refine, scan again at the refined supply.
    announce(progress, 1, range, period_s, plant.Ps);
    let first = scan(log, &setup, range, plant.Ps, progress);
    let &(n0, _) = first.iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
    announce_refine(progress, n0, period_s);
    let rough = refine(log, &setup, range, plant.Ps, n0, plant.Ps)?;
    announce(progress, 2, range, period_s, rough.ps_pa);
    let scan = scan(log, &setup, range, rough.ps_pa, progress);
    let &(n1, _) = scan.iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
    announce_refine(progress, n1, period_s);
    let refined = refine(log, &setup, range, plant.Ps, n1, rough.ps_pa)?;
    progress.phase("load pressure: fitting the groups at the refined dead time and supply");
    let d = plant.derived();
    let nominal = [1.0 / d.kh, d.ctp];
    let mut held = [false; 3];
    loop {
        let point = if held[2] {
            Point {
                ps_pa: plant.Ps,
                ..refined
            }
        } else {
            refined
        };
        let (phi, y) = pressure::regression(
            log,
            &setup,
            &Point {
                gain: point.gain.filter(|_| !held[2]),
                ..point
            },
        );
        let phi = if held[2] {
            phi.insert_column(4, 0.0)
        } else {
            phi
        };
        let (m, x0) = parametrisation(held, nominal);
        let fit = lsq::solve_affine(&phi, &y, &m, &x0)?;
        let groups = groups(&fit, &point, plant, held);
        let slot = [0usize, 1, 3];
        let worst = (0..3)
            .filter(|&i| !held[i] && !groups[slot[i]].determined)
            .max_by(|&i, &j| {
                groups[slot[i]]
                    .relative_half_width()
                    .total_cmp(&groups[slot[j]].relative_half_width())
            });
        if let (Some(i), true) = (worst, groups[2].determined) {
            held[i] = true;
            continue;
        }
        let edge = (point.n == range.n_min && range.n_min > 0) || point.n >= range.n_max;
        let dead_time = dead_time(&fit, &point, log.period_s, plant.dead_time_s, edge);
        let groups = if groups[2].determined {
            groups
        } else {
            groups.map(|g| {
                let why = "the valve's flow does not excite the log (flow gain not determined)";
                Estimate::held(g.name, g.unit, g.nominal, why.to_owned())
            })
        };
        return Some(PressureResult {
            dead_time,
            groups,
            scan,
            n: point.n,
            fit,
            at_scan_edge: edge,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::pressure::tests::open_loop_log;

    #[test]
    fn finds_a_fractional_dead_time_with_flow_gain_supply_and_leakage() {
        let nominal = PlantParams {
            dead_time_s: 0.1,
            ..PlantParams::default()
        };
        let plant = PlantParams {
            dead_time_s: 0.1037,
            Kv: 0.8 * nominal.Kv,
            Ps: 1.15 * nominal.Ps,
            Ci: 1.25 * nominal.Ci,
            beta_e: 0.8 * nominal.beta_e,
            ..nominal.clone()
        };
        let log = open_loop_log(&plant, 8.0);
        let r = identify(
            &log,
            &nominal,
            ScanRange {
                n_min: 90,
                n_max: 115,
            },
            &Progress::Silent,
        )
        .unwrap();
        assert!(r.dead_time.determined, "{}", r.dead_time);
        assert!((r.dead_time.value - 0.1037).abs() < 2e-5, "{}", r.dead_time);
        let d = plant.derived();
        for (g, want) in r.groups.iter().zip([d.kh, d.ctp, d.flow_gain, plant.Ps]) {
            assert!((g.value / want - 1.0).abs() < 0.01, "{g} vs {want}");
        }
    }
}
