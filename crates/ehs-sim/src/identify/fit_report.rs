//! The fit report: what the log excites, each group with its 95 % interval, the
//! regressions' residuals and conditioning, the replay of the nominal and the identified
//! model, what is written, and the warnings.

use std::fmt::{self, Write as _};
use std::path::Path;

use ehs_config::Config;

use super::dead_time::{PressureResult, ScanRange};
use super::estimate::Estimate;
use super::log::Log;
use super::lsq::Fit;
use super::mechanics::MechanicsResult;
use super::replay_fit::{self, ReplayError};
use super::update::Update;

/// Parameter pairs more correlated than this are reported.
const STRONG_CORRELATION: f64 = 0.9;
/// The residual's correlation is remarked on beyond this many equations' windows.
const LONG_CORRELATION_WINDOWS: usize = 3;

/// Everything the report says.
pub struct Report<'a> {
    log: &'a Log,
    mech: &'a MechanicsResult,
    press: &'a PressureResult,
    update: &'a Update,
    range: ScanRange,
    inertia_kg_m2: f64,
    nominal_replay: Option<ReplayError>,
    identified_replay: Option<ReplayError>,
}

impl<'a> Report<'a> {
    /// Replays both models and gathers the report.
    pub fn new(
        log: &'a Log,
        config: &Config,
        mech: &'a MechanicsResult,
        press: &'a PressureResult,
        update: &'a Update,
        range: ScanRange,
    ) -> Self {
        let nominal = &config.plant;
        // Both replays on the same windows: after the largest dead time of either.
        let nominal_n = (nominal.dead_time_s / log.period_s).floor() as usize;
        let start = range.n_max.max(nominal_n) + 2;
        let first = |_: &super::log::Segment| start;
        Self {
            log,
            mech,
            press,
            update,
            range,
            inertia_kg_m2: update.plant.J,
            nominal_replay: replay_fit::replay(log, nominal, nominal.dead_time_s, first),
            identified_replay: replay_fit::replay(
                log,
                &update.plant,
                update.dead_time_fractional_s,
                first,
            ),
        }
    }

    /// Every group, the dead time first.
    fn estimates(&self) -> impl Iterator<Item = &Estimate> {
        std::iter::once(&self.press.dead_time)
            .chain(self.mech.groups.iter())
            .chain(self.press.groups.iter())
    }

    /// The identified and the nominal model's angle RMS in the replay, rad, if the
    /// identified one replays the log worse (a NaN is worse than any number).
    pub fn worse_than_nominal(&self) -> Option<(f64, f64)> {
        let (n, i) = (self.nominal_replay?, self.identified_replay?);
        let (i, n) = (i.angle_rms_rad, n.angle_rms_rad);
        let worse = if i.is_nan() { !n.is_nan() } else { i > n };
        worse.then_some((i, n))
    }

    /// The warnings: unexcited groups, an unmodelled torque.
    pub fn warnings(&self) -> Vec<String> {
        let mut w: Vec<String> = self
            .estimates()
            .filter_map(|e| {
                e.why_not.as_ref().map(|why| {
                    format!(
                        "the log does not determine {}: {why}; the config's value is kept",
                        e.name
                    )
                })
            })
            .collect();
        if self.estimates().all(|e| !e.determined) {
            w.push(
                "nothing is excited: the log holds still or its motion does not separate any group"
                    .into(),
            );
        }
        let (d, hw) = self.mech.offset_rad_s2;
        let torque = d * self.inertia_kg_m2;
        let moved = self.mech.groups.iter().any(|g| g.determined);
        if moved && d.abs() > hw && torque.abs() > 0.5 {
            w.push(format!(
                "an unmodelled constant torque of {torque:.2} N m (T_ext; friction or a pressure-sensor offset?)"
            ));
        }
        w.extend(self.update.warnings.iter().cloned());
        w
    }

    /// Comment lines for the written config: what, when, from which log.
    pub fn header(&self, input: &Path, origin: &Path) -> Vec<String> {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let mut h = vec![
            format!(
                "[plant] identified by ehs-sim identify on {} from {} ({}, {} periods of {:.3} ms, {:.1} s)",
                super::config_out::utc_date_time(now),
                input.display(),
                self.log.format.name(),
                self.log.samples(),
                self.log.period_s * 1e3,
                self.log.samples() as f64 * self.log.period_s
            ),
            format!(
                "starting from {}; intervals are 95 % (docs/identification.md)",
                origin.display()
            ),
        ];
        h.extend(self.estimates().map(|e| e.to_string()));
        h.push("Keys marked 'identified' below were written; every other key and section is as it was.".into());
        h
    }

    fn correlations(fit: &Fit, names: &[&str]) -> String {
        let mut out = String::new();
        for i in 0..names.len() {
            for j in i + 1..names.len() {
                let r = fit.correlation(i, j);
                if r.abs() > STRONG_CORRELATION {
                    let _ = write!(out, " {}~{} {r:+.3}", names[i], names[j]);
                }
            }
        }
        if out.is_empty() { " none".into() } else { out }
    }

    fn fit_line(
        f: &mut fmt::Formatter<'_>,
        fit: &Fit,
        unit: &str,
        window: usize,
        names: &[&str],
    ) -> fmt::Result {
        let long = if fit.correlation_lag > LONG_CORRELATION_WINDOWS * window {
            " (longer than the windows: unmodelled dynamics or a model error)"
        } else {
            ""
        };
        writeln!(
            f,
            "  {} equations, residual RMS {:.3e} {unit}, correlated over {} periods{long}; \
             condition number {:.3e}; |correlation| > {STRONG_CORRELATION}:{}",
            fit.samples,
            fit.residual_rms,
            fit.correlation_lag,
            fit.condition,
            Self::correlations(fit, names)
        )
    }

    fn replay_line(f: &mut fmt::Formatter<'_>, name: &str, r: Option<ReplayError>) -> fmt::Result {
        match r {
            Some(r) => writeln!(
                f,
                "  {name:<11} angle RMS {:.4} deg (max {:.4}), load pressure RMS {:.1} kPa, {} windows",
                r.angle_rms_rad.to_degrees(),
                r.angle_max_rad.to_degrees(),
                r.pressure_rms_pa * 1e-3,
                r.windows
            ),
            None => writeln!(f, "  {name:<11} no window fits the log"),
        }
    }

    fn scan_line(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let at = |n: usize| self.press.scan.iter().find(|s| s.0 == n).map(|s| s.1);
        let best = self
            .press
            .scan
            .iter()
            .map(|s| s.1)
            .fold(f64::INFINITY, f64::min);
        let ratio = |n: Option<usize>| {
            n.and_then(at)
                .map_or("-".into(), |r| format!("{:.2}", r / best))
        };
        let n = self.press.n;
        writeln!(
            f,
            "  scan {:.0}..{:.0} ms: residual at n-1, n+1 (relative to the best) {}, {}; whole part {n} periods",
            self.range.n_min as f64 * self.log.period_s * 1e3,
            self.range.n_max as f64 * self.log.period_s * 1e3,
            ratio(n.checked_sub(1)),
            ratio(Some(n + 1))
        )
    }
}

impl fmt::Display for Report<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let log = self.log;
        writeln!(
            f,
            "ehs-sim identify: {} ({}): {} rows, {} used in {} segments, period {:.3} ms",
            log.path.display(),
            log.format.name(),
            log.rows,
            log.samples(),
            log.segments.len(),
            log.period_s * 1e3
        )?;
        writeln!(
            f,
            "dead time (load-pressure equation, fraction between samples):"
        )?;
        writeln!(f, "  {}", self.press.dead_time)?;
        self.scan_line(f)?;
        writeln!(
            f,
            "mechanics: J theta_dd = A1R P_L - B theta_dot - g sin(theta) - T_ext, divided by J:"
        )?;
        for g in &self.mech.groups {
            writeln!(f, "  {g}")?;
        }
        let (d, hw) = self.mech.offset_rad_s2;
        writeln!(
            f,
            "  T_ext/J    {d:>12.5e} +- {hw:<10.3e} rad/s^2 (not written: no key)"
        )?;
        let w = (super::mechanics::KERNEL_HALF_WIDTH_S / log.period_s).round() as usize;
        Self::fit_line(
            f,
            &self.mech.fit,
            "rad/s^2",
            2 * w,
            &["A1R/J", "B/J", "g/J", "T_ext/J"],
        )?;
        writeln!(
            f,
            "load pressure: dP_L/dt = kh (-A1R theta_dot - Ctp P_L + G u sqrt(Ps - sgn(u) P_L)):"
        )?;
        for g in &self.press.groups {
            writeln!(f, "  {g}")?;
        }
        let w = (super::dead_time::WINDOW_S / log.period_s).round() as usize;
        Self::fit_line(
            f,
            &self.press.fit,
            "rad",
            w,
            &["1/kh", "Ctp", "G", "G f", "dPs"],
        )?;
        writeln!(
            f,
            "replay (open loop from the log's currents, re-anchored every {} s):",
            replay_fit::WINDOW_S
        )?;
        Self::replay_line(f, "nominal", self.nominal_replay)?;
        Self::replay_line(f, "identified", self.identified_replay)?;
        writeln!(f, "written [plant] keys:")?;
        if self.update.changes.is_empty() {
            writeln!(f, "  none")?;
        }
        for c in &self.update.changes {
            writeln!(
                f,
                "  {:<15} {:>12.5e} -> {:<12.5e} ({:+.1} %)",
                c.key,
                c.old,
                c.new,
                100.0 * (c.new / c.old - 1.0)
            )?;
        }
        Ok(())
    }
}
