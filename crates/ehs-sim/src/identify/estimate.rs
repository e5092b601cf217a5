//! An identified group with its interval, and when the data count as determining it.

use std::fmt;

/// A group is taken as determined by the log when its 95 % interval's half-width is at
/// most this fraction of its value (a wider one says less than the nominal set's own
/// uncertainty of 10-25 %).
pub const MAX_RELATIVE_HALF_WIDTH: f64 = 0.1;
/// The dead time is taken as determined when its 95 % interval's half-width is at most
/// this, s.
pub const MAX_DEAD_TIME_HALF_WIDTH_S: f64 = 0.5e-3;

/// A value more than this factor off the config's is taken as implausible, not as
/// identified (a model that does not describe the log, or an unexcited direction whose
/// noise the fit explains).
pub const PLAUSIBLE_FACTOR: f64 = 10.0;

/// Relative systematic error of the batch equations, discretised at the control period,
/// added in quadrature to each group's statistical interval. The kernel sums take the
/// load pressure as smooth between samples, but it has a kink at every sample (the valve
/// current is held over a period): on noise-free simulated logs the groups come out
/// 0.01-0.14 % off (J, B/J, g/J about +0.1 %); this allows three times the largest seen.
pub const SYSTEMATIC_RELATIVE: f64 = 3e-3;
/// Systematic error of the dead time (4 us seen on noise-free logs), s.
pub const SYSTEMATIC_DEAD_TIME_S: f64 = 2e-5;

/// A statistical half-width with the systematic part `systematic` added in quadrature.
pub fn with_systematic(statistical: f64, systematic: f64) -> f64 {
    statistical.hypot(systematic)
}

/// One identifiable group of parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The group, e.g. `A1R/J`.
    pub name: &'static str,
    /// Its SI unit.
    pub unit: &'static str,
    /// Estimated value (the nominal one where not determined).
    pub value: f64,
    /// Half-width of the 95 % interval (infinite where not excited).
    pub half_width: f64,
    /// The value in the input config.
    pub nominal: f64,
    /// Whether the log determines it (else the config's value is kept).
    pub determined: bool,
    /// Why it is not determined, if it is not.
    pub why_not: Option<String>,
}

impl Estimate {
    /// A group estimated with the statistical half-width `statistical` (the systematic
    /// part is added here), determined if the interval is narrow enough and the value
    /// physical (`positive` groups must be > 0).
    pub fn relative(
        name: &'static str,
        unit: &'static str,
        (value, statistical): (f64, f64),
        nominal: f64,
        positive: bool,
    ) -> Self {
        let half_width = with_systematic(statistical, SYSTEMATIC_RELATIVE * value.abs());
        let why_not = if !value.is_finite() || !half_width.is_finite() {
            Some("not excited".to_owned())
        } else if positive && value <= 0.0 {
            Some(format!("implausible value {value:.4e} (must be > 0)"))
        } else if nominal != 0.0
            && !(1.0 / PLAUSIBLE_FACTOR..=PLAUSIBLE_FACTOR).contains(&(value / nominal))
        {
            Some(format!(
                "implausible value {value:.4e}, more than {PLAUSIBLE_FACTOR} times off the config's"
            ))
        } else if half_width > MAX_RELATIVE_HALF_WIDTH * value.abs() {
            Some(format!(
                "interval +-{:.0} % wider than {:.0} %",
                100.0 * half_width / value.abs().max(f64::MIN_POSITIVE),
                100.0 * MAX_RELATIVE_HALF_WIDTH
            ))
        } else {
            None
        };
        Self {
            name,
            unit,
            value,
            half_width,
            nominal,
            determined: why_not.is_none(),
            why_not,
        }
    }

    /// A group held at its nominal value, with the reason.
    pub fn held(name: &'static str, unit: &'static str, nominal: f64, why: String) -> Self {
        Self {
            name,
            unit,
            value: nominal,
            half_width: f64::INFINITY,
            nominal,
            determined: false,
            why_not: Some(why),
        }
    }

    /// Relative half-width of the interval (infinite for a zero value).
    pub fn relative_half_width(&self) -> f64 {
        if self.value == 0.0 {
            f64::INFINITY
        } else {
            self.half_width / self.value.abs()
        }
    }

    /// Value over nominal.
    pub fn ratio(&self) -> f64 {
        self.value / self.nominal
    }
}

impl fmt::Display for Estimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<10} {:>12.5e} +- {:<10.3e} ({:>5.2} %) {:<16} nominal {:>11.4e} ({})",
            self.name,
            self.value,
            self.half_width,
            100.0 * self.relative_half_width(),
            self.unit,
            self.nominal,
            if self.nominal == 0.0 {
                "-".to_owned()
            } else {
                format!("x{:.4}", self.ratio())
            }
        )?;
        match &self.why_not {
            Some(why) => write!(f, "  NOT DETERMINED: {why}; config value kept"),
            None => Ok(()),
        }
    }
}
