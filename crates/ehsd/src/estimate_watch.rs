//! The supervisor's watch over the online dead-time estimate: warnings, never trips. The
//! estimate may leave a band around `[plant] dead_time_s` (`[safety] dead_time_band_s`),
//! or sit at an end of its search span (the true dead time may be beyond it): either
//! means the configured dead time is wrong and the plant should be re-identified, while
//! the adapted predictor still tracks. Each excursion is reported once when it begins
//! and once when it ends, off the control thread.

use ehs_socket::WarningInfo;

use ehs_loop::telemetry::CycleRecord;

/// An excursion ends once its condition has been false for this long, s: an estimate
/// hopping across the band's edge is one excursion, not many.
pub const CLEAR_AFTER_S: f64 = 1.0;

/// What the watch warns about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Warning {
    /// The dead-time estimate is further than the band from `[plant] dead_time_s`.
    DeadTimeOutsideBand,
    /// The dead-time estimate sits at an end of its search span.
    DeadTimeAtSearchLimit,
}

impl Warning {
    /// Both warnings, in code order.
    pub const ALL: [Self; 2] = [Self::DeadTimeOutsideBand, Self::DeadTimeAtSearchLimit];

    /// The stable code, logged and reported as `W201`, `W202`.
    pub const fn code(self) -> u16 {
        match self {
            Self::DeadTimeOutsideBand => 201,
            Self::DeadTimeAtSearchLimit => 202,
        }
    }

    /// The name `ehsctl status` shows.
    pub const fn name(self) -> &'static str {
        match self {
            Self::DeadTimeOutsideBand => "DeadTimeOutsideBand",
            Self::DeadTimeAtSearchLimit => "DeadTimeAtSearchLimit",
        }
    }
}

/// A warning that began or ended with a record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Change {
    /// Which.
    pub warning: Warning,
    /// True when it began, false when it ended.
    pub began: bool,
    /// The dead-time estimate then, s.
    pub estimate_s: f64,
}

/// One warning's excursion state.
#[derive(Clone, Copy, Debug, Default)]
struct Excursion {
    active: bool,
    /// Since when (record time) the condition has been false during an excursion.
    clear_since_s: Option<f64>,
}

impl Excursion {
    /// Takes this record's condition at `t_s`; whether the excursion began (`Some(true)`)
    /// or ended (`Some(false)`).
    fn update(&mut self, condition: bool, t_s: f64) -> Option<bool> {
        if condition {
            self.clear_since_s = None;
            if !self.active {
                self.active = true;
                return Some(true);
            }
        } else if self.active {
            let since = *self.clear_since_s.get_or_insert(t_s);
            if t_s - since >= CLEAR_AFTER_S {
                *self = Self::default();
                return Some(false);
            }
        }
        None
    }
}

/// The dead-time watch.
#[derive(Clone, Debug, Default)]
pub struct DeadTimeWatch {
    outside: Excursion,
    at_limit: Excursion,
    estimate_s: f64,
    nominal_s: f64,
    band_s: f64,
}

impl DeadTimeWatch {
    /// Takes one record against `nominal_s` (`[plant] dead_time_s`) and `band_s`; the
    /// warnings that began or ended with it. Records without an estimate (NaN: a law
    /// without adaptation) change nothing.
    pub fn update(&mut self, r: &CycleRecord, nominal_s: f64, band_s: f64) -> Vec<Change> {
        let estimate = r.estimates.dead_time_s;
        if !estimate.is_finite() {
            return Vec::new();
        }
        (self.estimate_s, self.nominal_s, self.band_s) = (estimate, nominal_s, band_s);
        // Whole periods: a hair's breadth of rounding must not decide the band.
        let outside = (estimate - nominal_s).abs() > band_s + 1e-9;
        let at_limit = r.estimates.dead_time_at_limit;
        [
            (
                Warning::DeadTimeOutsideBand,
                self.outside.update(outside, r.t_s),
            ),
            (
                Warning::DeadTimeAtSearchLimit,
                self.at_limit.update(at_limit, r.t_s),
            ),
        ]
        .into_iter()
        .filter_map(|(warning, change)| {
            change.map(|began| Change {
                warning,
                began,
                estimate_s: estimate,
            })
        })
        .collect()
    }

    /// Whether `warning` is in force.
    pub fn active(&self, warning: Warning) -> bool {
        match warning {
            Warning::DeadTimeOutsideBand => self.outside.active,
            Warning::DeadTimeAtSearchLimit => self.at_limit.active,
        }
    }

    /// The warnings in force, for `status`.
    pub fn warnings(&self) -> Vec<WarningInfo> {
        Warning::ALL
            .into_iter()
            .filter(|&w| self.active(w))
            .map(|w| WarningInfo {
                code: w.code(),
                kind: w.name().into(),
                message: self.message(w, self.estimate_s),
            })
            .collect()
    }

    /// One line about `warning` with the estimate `estimate_s`.
    pub fn message(&self, warning: Warning, estimate_s: f64) -> String {
        match warning {
            Warning::DeadTimeOutsideBand => format!(
                "dead-time estimate {estimate_s:.3} s is {:.3} s from [plant] dead_time_s \
                 ({:.3} s), beyond [safety] dead_time_band_s ({:.3} s): the configured dead \
                 time is wrong (re-identify the plant)",
                (estimate_s - self.nominal_s).abs(),
                self.nominal_s,
                self.band_s
            ),
            Warning::DeadTimeAtSearchLimit => format!(
                "dead-time estimate {estimate_s:.3} s at an end of its search span ([plant] \
                 dead_time_s +- [controller.adaptation] dead_time_search_s): the true dead \
                 time may be beyond it (re-identify the plant)"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_loop::estimates::Estimates;

    fn record(t_s: f64, dead_time_s: f64, at_limit: bool) -> CycleRecord {
        CycleRecord {
            t_s,
            estimates: Estimates {
                dead_time_s,
                dead_time_at_limit: at_limit,
                ..Estimates::default()
            },
            ..CycleRecord::default()
        }
    }

    /// Feeds `dead_time_s(t)` every millisecond for `seconds`; the changes.
    fn feed(
        w: &mut DeadTimeWatch,
        from_s: f64,
        seconds: f64,
        f: impl Fn(f64) -> f64,
    ) -> Vec<Change> {
        let n = (seconds * 1e3) as usize;
        (0..n)
            .flat_map(|k| {
                let t = from_s + k as f64 * 1e-3;
                let d = f(t);
                w.update(&record(t, d, false), 0.1, 0.010)
            })
            .collect()
    }

    #[test]
    fn inside_the_band_nothing_is_raised() {
        let mut w = DeadTimeWatch::default();
        assert!(feed(&mut w, 0.0, 5.0, |_| 0.110).is_empty());
        assert!(feed(&mut w, 5.0, 5.0, |_| 0.090).is_empty());
        assert!(w.warnings().is_empty());
    }

    #[test]
    fn an_excursion_is_raised_once_and_cleared_once() {
        let mut w = DeadTimeWatch::default();
        // Leaves, hops across the edge every 0.3 s for 3 s, comes back for good.
        let changes = feed(&mut w, 0.0, 3.0, |t| {
            if (t * 10.0) as u64 % 6 < 3 {
                0.111
            } else {
                0.110
            }
        });
        assert_eq!(changes.len(), 1, "{changes:?}");
        assert!(changes[0].began && changes[0].warning == Warning::DeadTimeOutsideBand);
        assert!(feed(&mut w, 3.0, 0.001, |_| 0.111).is_empty());
        let status = w.warnings();
        assert_eq!(status.len(), 1);
        assert_eq!(status[0].code, 201);
        assert!(
            status[0].message.contains("0.011 s from"),
            "{}",
            status[0].message
        );
        let changes = feed(&mut w, 3.0, 2.0, |_| 0.107);
        assert_eq!(changes.len(), 1, "{changes:?}");
        assert!(!changes[0].began);
        assert!(w.warnings().is_empty());
        // A new excursion is a new warning.
        assert_eq!(feed(&mut w, 5.0, 0.1, |_| 0.088).len(), 1);
    }

    #[test]
    fn the_search_limit_is_its_own_warning_and_nan_changes_nothing() {
        let mut w = DeadTimeWatch::default();
        let changes = w.update(&record(0.0, 0.112, true), 0.1, 0.010);
        assert_eq!(changes.len(), 2, "{changes:?}");
        assert!(w.active(Warning::DeadTimeAtSearchLimit));
        assert!(
            w.update(&record(0.001, f64::NAN, false), 0.1, 0.010)
                .is_empty()
        );
        assert_eq!(w.warnings().len(), 2);
    }
}
