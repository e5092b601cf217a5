//! What a logged value may be before it is taken as corrupt: each column read within
//! [`FACTOR`] times what the config's actuator can do. A value beyond it is no
//! measurement the model can mean (a corrupt row, a unit error) and would only reach the
//! regressions as numbers the least squares cannot use (1e150 squared is 1e300; summed it
//! overflows): the log is refused at its line instead.

use ehs_config::Config;

/// How far beyond the config's rating a logged magnitude may lie.
pub const FACTOR: f64 = 10.0;
/// Largest |t_s|, s (31 years: a Unix time in seconds fits, and a microsecond is still
/// resolved).
pub const MAX_TIME_S: f64 = 1e9;
/// Shortest control period (median time step) read, s: the windows and the dead-time
/// scan are whole periods, so their sizes are set by it.
pub const MIN_PERIOD_S: f64 = 1e-4;
/// Longest control period read, s (the load-pressure window is 10 ms).
pub const MAX_PERIOD_S: f64 = 1e-2;

/// The largest magnitudes read, from the config.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// |pl_pa|: [`FACTOR`] times the supply pressure `Ps`, Pa.
    pub pl_pa: f64,
    /// |current_a|: [`FACTOR`] times the valve's `rated_current`, A.
    pub current_a: f64,
    /// |theta_meas_rad|: [`FACTOR`] times the larger of the hard angle limits, rad.
    pub theta_rad: f64,
    /// |speed| between two consecutive rows of a segment: [`FACTOR`] times the no-load
    /// speed at the rated current, rad/s.
    pub speed_rad_s: f64,
}

impl Bounds {
    /// The bounds of `config`'s actuator.
    pub fn of(config: &Config) -> Self {
        let plant = &config.plant;
        let limits = &config.limits;
        let angle_deg = limits
            .angle_hard_min_deg
            .abs()
            .max(limits.angle_hard_max_deg.abs());
        Self {
            pl_pa: FACTOR * plant.Ps,
            current_a: FACTOR * plant.rated_current,
            theta_rad: FACTOR * angle_deg.to_radians(),
            speed_rad_s: FACTOR * plant.derived().no_load_speed_rad_s(plant.rated_current),
        }
    }

    /// Why the finite value `v` of column `name` is beyond its bound, if it is
    /// (`t_s`, `current_a`, `theta_meas_rad`, `pl_pa`; other names are not bounded).
    pub fn refuse(&self, name: &str, v: f64) -> Option<String> {
        let (bound, unit, what) = match name {
            "t_s" => (MAX_TIME_S, "s", "the largest time read".to_owned()),
            "current_a" => (
                self.current_a,
                "A",
                format!("{FACTOR} x the config's rated_current"),
            ),
            "theta_meas_rad" => (
                self.theta_rad,
                "rad",
                format!("{FACTOR} x the config's larger hard angle limit"),
            ),
            "pl_pa" => (
                self.pl_pa,
                "Pa",
                format!("{FACTOR} x the config's supply pressure Ps"),
            ),
            _ => return None,
        };
        (v.abs() > bound).then(|| {
            format!(
                "{name} {v:e} {unit} is beyond {bound:e} {unit} ({what}): no value the model \
                 can mean (a corrupt row or a unit error?)"
            )
        })
    }

    /// Why the step from angle `prev` to `theta` over `dt_s` is too fast, if it is.
    pub fn refuse_speed(&self, prev: f64, theta: f64, dt_s: f64) -> Option<String> {
        let speed = (theta - prev) / dt_s;
        (speed.abs() > self.speed_rad_s).then(|| {
            format!(
                "theta_meas_rad {theta:e} rad after {prev:e} rad {dt_s:e} s earlier is \
                 {speed:e} rad/s, beyond {:e} rad/s ({FACTOR} x the config's no-load speed \
                 at the rated current): no motion the model can mean (a corrupt row?)",
                self.speed_rad_s
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nominal_bounds_are_ten_times_the_ratings() {
        let b = Bounds::of(&Config::default());
        assert_eq!(b.pl_pa, 1e8);
        assert_eq!(b.current_a, 0.1);
        assert!((b.theta_rad - 60f64.to_radians() * 10.0).abs() < 1e-12);
        assert!((b.speed_rad_s - 58.6).abs() < 0.2, "{}", b.speed_rad_s);
        assert!(b.refuse("pl_pa", 9.9e7).is_none());
        let why = b.refuse("pl_pa", -1e150).unwrap();
        assert!(why.starts_with("pl_pa -1e150 Pa is beyond 1e8 Pa"), "{why}");
        assert!(
            b.refuse("current_a", 0.2)
                .unwrap()
                .contains("rated_current")
        );
        assert!(b.refuse("t_s", 2e9).is_some() && b.refuse("other", 1e300).is_none());
        assert!(b.refuse_speed(0.0, 0.001, 1e-3).is_none());
        assert!(
            b.refuse_speed(0.0, 0.1, 1e-3)
                .unwrap()
                .contains("1e2 rad/s")
        );
    }
}
