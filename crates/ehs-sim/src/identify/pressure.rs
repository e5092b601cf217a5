//! The load-pressure equation in batch form, over windows of the delayed measurements
//! (as `ehs-control`'s online `delay_gain.rs`), for a candidate dead time of n whole
//! samples plus a fraction f.
//!
//! `dP_L/dt = kh (-A1R theta_dot - Ctp P_L - Cts Ps + Q_L)` integrated over the window of
//! w periods ending at measurement k, divided by A1R (geometry, known), reads in rad:
//!
//! ```text
//! theta(k) - theta(k-w) + Cts Ps w T / A1R
//!     = c phi_c + Ctp phi_l + G F_n + (G f) D_n
//! phi_c = -(P_L(k) - P_L(k-w)) / A1R              c = 1/kh, m^3/Pa
//! phi_l = -T/A1R sum_j P_L(j+1/2)                  Ctp, m^3/(s Pa)
//! F_n   =  T/A1R sum_j u(j-n) r(Ps - sgn(u) P_L(j+1/2))     G = Cd w Kv / sqrt(rho)
//! D_n   =  F_{n+1} - F_n
//! ```
//!
//! j runs over the window's periods, u(i) is the current applied over period i and r
//! the model's regularised orifice root. With a dead time of (n + f) periods the current
//! acting over measured period j is u(j-n-1) for its first fraction f and u(j-n) for the
//! rest, so the flow term is G ((1-f) F_n + f F_{n+1}): linear in (G, G f). The supply
//! pressure enters through r only; it is estimated by Gauss-Newton, with the column
//! `d(model)/dPs` built at the current estimates.

use ehs_model::regularised_sqrt;
use nalgebra::{DMatrix, DVector, Matrix4, Vector4};

use super::log::{Log, Segment};
use super::lsq;

/// Number of columns with the supply pressure's.
pub const COLUMNS: usize = 5;
/// Step of the numerical derivative of the orifice root, Pa.
const ROOT_STEP_PA: f64 = 10.0;

/// What the regression needs from the config and the scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setup {
    /// A1R (geometry), m^3/rad.
    pub a1r_m3_rad: f64,
    /// Leakage coefficient on the supply (0 for eta = 1), m^3/(s Pa).
    pub cts: f64,
    /// Laminar band of the orifice root, Pa.
    pub laminar_band_pa: f64,
    /// Window, periods.
    pub window: usize,
    /// Periods of current history before the first window (the largest candidate dead
    /// time plus one), so that every candidate is fitted on the same equations.
    pub history: usize,
    /// Control period, s.
    pub period_s: f64,
}

/// Where the regression is evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Whole periods of dead time.
    pub n: usize,
    /// Supply pressure, Pa.
    pub ps_pa: f64,
    /// (G, G f) at which the supply pressure's column is built; None: no such column.
    pub gain: Option<(f64, f64)>,
}

/// Prefix sums of the flow term per period at dead time `n` and of its derivative in Ps.
fn flow_sums(seg: &Segment, setup: &Setup, n: usize, ps: f64) -> (Vec<f64>, Vec<f64>) {
    let len = seg.len();
    let (mut q, mut dq) = (vec![0.0; len], vec![0.0; len]);
    let root = |dp: f64| regularised_sqrt(dp, setup.laminar_band_pa);
    for j in n..len - 1 {
        let u = seg.current_a[j - n];
        let pm = 0.5 * (seg.pl_pa[j] + seg.pl_pa[j + 1]);
        let dp = if u >= 0.0 { ps - pm } else { ps + pm };
        q[j + 1] = q[j] + u * root(dp);
        dq[j + 1] =
            dq[j] + u * (root(dp + ROOT_STEP_PA) - root(dp - ROOT_STEP_PA)) / (2.0 * ROOT_STEP_PA);
    }
    (q, dq)
}

/// The flow sums of one segment at dead time n, and at n + 1 for the fractional model.
struct Flow {
    n: (Vec<f64>, Vec<f64>),
    next: Option<(Vec<f64>, Vec<f64>)>,
}

/// The flow sums of every segment long enough for the history (None for the others);
/// at n + 1 too if `fractional`.
fn flows(log: &Log, setup: &Setup, point: &Point, fractional: bool) -> Vec<Option<Flow>> {
    log.segments
        .iter()
        .map(|seg| {
            (seg.len() > setup.history + setup.window).then(|| Flow {
                n: flow_sums(seg, setup, point.n, point.ps_pa),
                next: fractional.then(|| flow_sums(seg, setup, point.n + 1, point.ps_pa)),
            })
        })
        .collect()
}

/// Calls `f(row, y)` for every window of every segment with `flows`; the row is the
/// regression's [`COLUMNS`] and then `dF_n/dPs` (for the scan). Without the flow at
/// n + 1, `D_n` and the supply's column are 0.
fn visit(
    log: &Log,
    setup: &Setup,
    point: &Point,
    flows: &[Option<Flow>],
    mut f: impl FnMut(&[f64; COLUMNS + 1], f64),
) {
    let (w, t, a1r) = (setup.window, setup.period_s, setup.a1r_m3_rad);
    let scale = t / a1r;
    for (seg, flow) in log.segments.iter().zip(flows) {
        let Some(Flow { n: (q0, dq0), next }) = flow else {
            continue;
        };
        let (th, pl) = (&seg.theta_rad, &seg.pl_pa);
        let mut pl_sum: f64 = (setup.history..setup.history + w)
            .map(|j| 0.5 * (pl[j] + pl[j + 1]))
            .sum();
        for k in setup.history + w..seg.len() {
            if k > setup.history + w {
                pl_sum += 0.5 * (pl[k - 1] + pl[k] - pl[k - w - 1] - pl[k - w]);
            }
            let sum = |p: &[f64]| p[k] - p[k - w];
            let f_n = scale * sum(q0);
            let (d_n, d_ps) = next.as_ref().map_or((0.0, 0.0), |(q1, dq1)| {
                let d_ps = point.gain.map_or(0.0, |(g, gf)| {
                    scale * ((g - gf) * sum(dq0) + gf * sum(dq1)) - setup.cts * w as f64 * scale
                });
                (scale * (sum(q1) - sum(q0)), d_ps)
            });
            let y = th[k] - th[k - w] + setup.cts * point.ps_pa * w as f64 * scale;
            let df_n = scale * sum(dq0);
            let row = [
                -(pl[k] - pl[k - w]) / a1r,
                -scale * pl_sum,
                f_n,
                d_n,
                d_ps,
                df_n,
            ];
            f(&row, y);
        }
    }
}

/// The regression at `point`: 5 columns with the supply pressure's, else 4.
pub fn regression(log: &Log, setup: &Setup, point: &Point) -> (DMatrix<f64>, DVector<f64>) {
    let cols = if point.gain.is_some() {
        COLUMNS
    } else {
        COLUMNS - 1
    };
    let (mut phi, mut y) = (Vec::new(), Vec::new());
    let flows = flows(log, setup, point, true);
    visit(log, setup, point, &flows, |row, yk| {
        phi.extend_from_slice(&row[..cols]);
        y.push(yk);
    });
    (
        DMatrix::from_row_slice(y.len(), cols, &phi),
        DVector::from_vec(y),
    )
}

/// Sum of squared residuals at a whole-sample dead time of `n` periods and the supply
/// pressure linearised about `ps_pa` (columns phi_c, phi_l, F_n, dF_n/dPs: c, Ctp, G and
/// G dPs fitted), by the column-scaled normal equations and a second pass for the
/// residual; and the equations used. For the dead-time scan: no matrix is built.
///
/// A whole-sample scan, not the fractional model: with (F_n, D_n) a wrong n fits almost
/// as well by extrapolating (f outside [0, 1]), while with F_n alone a period's error
/// leaves the flow's whole change over a period in the residual. The supply's column
/// matters: with the supply 15 % off and a chattering current (both flow directions
/// within a few periods), a fixed supply moves the residual's minimum by 13 periods.
pub fn rss(log: &Log, setup: &Setup, n: usize, ps_pa: f64) -> Option<(f64, usize)> {
    let point = Point {
        n,
        ps_pa,
        gain: None,
    };
    let (mut ata, mut aty, mut rows) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros(), 0);
    let flows = flows(log, setup, &point, false);
    visit(log, setup, &point, &flows, |row, y| {
        let a = Vector4::new(row[0], row[1], row[2], row[5]);
        ata += a * a.transpose();
        aty += a * y;
        rows += 1;
    });
    if rows <= 4 || !ata.iter().chain(aty.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let d = Matrix4::from_diagonal(
        &ata.diagonal()
            .map(|v| if v > 0.0 { 1.0 / v.sqrt() } else { 1.0 }),
    );
    let x = d
        * (d * ata * d)
            .try_svd(true, true, lsq::SVD_EPS, lsq::MAX_SVD_ITERATIONS)?
            .solve(&(d * aty), 1e-14)
            .ok()?;
    let mut sum = 0.0;
    visit(log, setup, &point, &flows, |row, y| {
        let e = y - (row[0] * x[0] + row[1] * x[1] + row[2] * x[2] + row[5] * x[3]);
        sum += e * e;
    });
    sum.is_finite().then_some((sum, rows))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::identify::log::LogFormat;
    use ehs_model::{FractionalDeadTime, Plant, PlantParams, PlantState};

    /// An open-loop log of `plant` driven by a multi-tone current with a weak angle
    /// feedback (on the true angle, so the dead time does not destabilise it).
    pub(crate) fn open_loop_log(plant: &PlantParams, seconds: f64) -> Log {
        let period_s = 1e-3;
        let mut p = Plant::new(plant);
        let pl0 = plant.gravity_torque * 0.2f64.sin() / plant.derived().a1r;
        let start = PlantState {
            theta_rad: 0.2,
            pl_pa: pl0,
            ..PlantState::default()
        };
        p.set_state(start);
        let mut delay = FractionalDeadTime::new(plant.dead_time_s, period_s, start);
        let mut seg = Segment::default();
        for k in 0..(seconds / period_s) as usize {
            let t = k as f64 * period_s;
            let seen = delay.push(p.state());
            let w = 2.0 * std::f64::consts::PI * t;
            let u = 0.002 * (0.4 * w).sin() + 0.0015 * (1.7 * w).cos() + 0.001 * (5.3 * w).sin()
                - 0.01 * (p.state().theta_rad - 0.2);
            seg.t_s.push(t);
            seg.theta_rad.push(seen.theta_rad);
            seg.pl_pa.push(seen.pl_pa);
            seg.current_a.push(u);
            p.advance(u, 0.0, period_s);
        }
        Log {
            path: "synthetic".into(),
            format: LogFormat::Sim,
            period_s,
            segments: vec![seg],
            rows: 0,
            skipped_rows: 0,
        }
    }

    fn setup(plant: &PlantParams) -> Setup {
        let d = plant.derived();
        Setup {
            a1r_m3_rad: d.a1r,
            cts: d.cts,
            laminar_band_pa: plant.laminar_band,
            window: 10,
            history: 120,
            period_s: 1e-3,
        }
    }

    #[test]
    fn the_true_dead_time_and_supply_fit_best_and_the_groups_are_recovered() {
        let plant = PlantParams {
            dead_time_s: 0.1063,
            Kv: 0.8 * 1.2827e-2,
            Ci: 3e-13,
            ..PlantParams::default()
        };
        let log = open_loop_log(&plant, 6.0);
        let s = setup(&plant);
        let at = |n| rss(&log, &s, n, plant.Ps).unwrap().0;
        assert!(
            at(106) < 0.5 * at(105).min(at(107)),
            "{} {} {}",
            at(105),
            at(106),
            at(107)
        );
        assert!(at(105) < at(104) && at(107) < at(108));
        let point = Point {
            n: 106,
            ps_pa: plant.Ps,
            gain: None,
        };
        let (phi, y) = regression(&log, &s, &point);
        let fit = lsq::solve(&phi, &y).unwrap();
        let d = plant.derived();
        let want = [1.0 / d.kh, d.ctp, d.flow_gain, d.flow_gain * 0.3];
        // The fraction to 0.01 periods (10 us), the rest to 0.2 %.
        for (i, w) in want.iter().enumerate() {
            let tol = if i == 3 { 0.033 } else { 2e-3 };
            assert!((fit.x[i] / w - 1.0).abs() < tol, "{i}: {} vs {w}", fit.x[i]);
        }
        // The supply pressure's column at the truth gives no correction.
        let point = Point {
            gain: Some((fit.x[2], fit.x[3])),
            ..point
        };
        let (phi, y) = regression(&log, &s, &point);
        let fit = lsq::solve(&phi, &y).unwrap();
        assert!(fit.x[4].abs() < 1e-3 * plant.Ps, "{}", fit.x[4]);
        // Gauss-Newton from 20 % low converges on it.
        let mut p = Point {
            ps_pa: 0.8 * plant.Ps,
            ..point
        };
        for _ in 0..6 {
            let (phi, y) = regression(&log, &s, &p);
            let fit = lsq::solve(&phi, &y).unwrap();
            p = Point {
                ps_pa: p.ps_pa + fit.x[4],
                gain: Some((fit.x[2], fit.x[3])),
                ..p
            };
        }
        assert!((p.ps_pa / plant.Ps - 1.0).abs() < 2e-3, "{}", p.ps_pa);
    }
}
