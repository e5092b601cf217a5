//! Multi-sine excitation for closed-loop identification of the joint.

use std::f64::consts::TAU;

use crate::demand::{Demand, product_bounds, septic_weight_bounds, widen};
use crate::error::{Invalid, angle_rad, angle_within_limit, at_least, positive};
use crate::limits::Peaks;
use crate::poly::to_sample;
use crate::{
    MAX_ANGLE_DEG, MAX_FREQUENCY_HZ, MIN_TRANSITION_S, RefSample, Shape, Trajectory, domain_time,
};

/// Largest |speed| an excitation may demand, rad/s: well under half the nominal actuator's
/// no-load speed (5.86 rad/s at rated current), so the valve keeps authority to correct.
pub const EXCITATION_VELOCITY_MAX_RAD_S: f64 = 2.5;
/// Largest |acceleration| an excitation may demand, rad/s^2 (see [`crate::PathLimits`]).
pub const EXCITATION_ACCELERATION_MAX_RAD_S2: f64 = 60.0;
/// Number of log-spaced frequencies asked for; rounding to harmonics merges some.
const LINES: usize = 16;
/// Lowest fundamental, Hz: one period (and the peak scan at construction) is at most 20 s.
pub const EXCITATION_MIN_FREQUENCY_HZ: f64 = 0.05;
/// Longest excitation, s.
const MAX_DURATION_S: f64 = 3600.0;
/// Time step of the peak scan at construction, s. Between scan points a peak can hide by
/// at most `step^2 / 8` times the next derivative: with the defaults 1e-5 rad, 1e-4 rad/s
/// and 6e-3 rad/s^2.
const SCAN_STEP_S: f64 = 5e-4;

/// The settings of an [`Excitation`], SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExcitationSettings {
    /// Angle the excitation swings about, rad.
    pub center_rad: f64,
    /// Largest |deviation| from the centre, rad (reached exactly).
    pub amplitude_rad: f64,
    /// Lowest frequency, the fundamental, Hz: the multi-sine repeats with its period.
    pub min_frequency_hz: f64,
    /// Highest frequency, Hz (rounded to a harmonic of the fundamental).
    pub max_frequency_hz: f64,
    /// Whole length, fades included, s.
    pub duration_s: f64,
    /// Length of the fade-in and of the fade-out, s.
    pub fade_s: f64,
}

impl ExcitationSettings {
    /// The range checks of [`Excitation::new`] without building it (cheap): `center ±
    /// amplitude` within ±120 deg, amplitude > 0, fundamental in [0.05, max/2] Hz, highest
    /// frequency up to 20 Hz, fade >= 1 ms, duration in [2 fades + one period, 3600 s].
    pub fn validate(&self) -> Result<(), Invalid> {
        angle_rad("center_rad", self.center_rad)?;
        positive("amplitude_rad", self.amplitude_rad)?;
        if !angle_within_limit(self.center_rad.abs() + self.amplitude_rad) {
            return Err(Invalid::new(
                "amplitude_rad",
                format!(
                    "center {} ± amplitude {} rad exceeds the {MAX_ANGLE_DEG} deg limit",
                    self.center_rad, self.amplitude_rad
                ),
            ));
        }
        at_least(
            "min_frequency_hz",
            self.min_frequency_hz,
            EXCITATION_MIN_FREQUENCY_HZ,
        )?;
        at_least(
            "max_frequency_hz",
            self.max_frequency_hz,
            2.0 * self.min_frequency_hz,
        )?;
        if self.max_frequency_hz > MAX_FREQUENCY_HZ {
            return Err(Invalid::new(
                "max_frequency_hz",
                format!(
                    "must be <= {MAX_FREQUENCY_HZ}, got {}",
                    self.max_frequency_hz
                ),
            ));
        }
        at_least("fade_s", self.fade_s, MIN_TRANSITION_S)?;
        let shortest_s = 2.0 * self.fade_s + 1.0 / self.min_frequency_hz;
        at_least("duration_s", self.duration_s, shortest_s)?;
        if self.duration_s > MAX_DURATION_S {
            return Err(Invalid::new(
                "duration_s",
                format!("must be <= {MAX_DURATION_S}, got {}", self.duration_s),
            ));
        }
        Ok(())
    }
}

/// One sine: `amplitude * sin(omega t + phase)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Line {
    omega_rad_s: f64,
    amplitude_rad: f64,
    phase_rad: f64,
}

/// A multi-sine about a centre angle for closed-loop identification, faded in from and out
/// to rest at the centre.
///
/// `theta(t) = center + w(t) * m(t)`, where `m` is a sum of sines at harmonics `k * f0` of
/// the fundamental `f0 = min_frequency_hz`, the 16 frequencies log-spaced from `f0` to
/// `max_frequency_hz` rounded to harmonics (duplicates merged). Each line has the amplitude
/// `c / k` (the same speed amplitude for every line): the low lines swing the angle widely,
/// which separates gravity `sin(theta)` from the rest, and the high lines carry the
/// acceleration that identifies the inertia; the speed is rich throughout (damping). The
/// phases are Schroeder's, `phi_i = -2 pi sum_{l<i} (k_i - k_l) p_l` with `p_l` the lines'
/// power fractions, which keeps the crest factor low; `c` makes the largest |m| over one
/// period exactly `amplitude_rad`. `w` is the septic smoothstep over `fade_s` at both ends
/// (three vanishing derivatives), so the path starts at rest at the centre, keeps three
/// continuous derivatives, and holds the centre from `duration_s` on.
///
/// Deterministic: the same settings give the same path, bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct Excitation {
    center_rad: f64,
    period_s: f64,
    fade_s: f64,
    inv_fade_s: f64,
    duration_s: f64,
    lines: [Line; LINES],
    count: usize,
    peaks: Peaks,
}

impl Excitation {
    /// An excitation with these settings, if they pass [`ExcitationSettings::validate`]
    /// and its peak speed and acceleration are within [`EXCITATION_VELOCITY_MAX_RAD_S`]
    /// and [`EXCITATION_ACCELERATION_MAX_RAD_S2`]. Keys in errors are the field names.
    pub fn new(settings: &ExcitationSettings) -> Result<Self, Invalid> {
        let s = settings;
        s.validate()?;
        let period_s = 1.0 / s.min_frequency_hz;
        let (lines, count) = schroeder_lines(s.min_frequency_hz, s.max_frequency_hz);
        let mut excitation = Self {
            center_rad: s.center_rad,
            period_s,
            fade_s: s.fade_s,
            inv_fade_s: 1.0 / s.fade_s,
            duration_s: s.duration_s,
            lines,
            count,
            peaks: Peaks::default(),
        };
        let largest = excitation.largest_deviation_rad();
        for line in &mut excitation.lines[..count] {
            line.amplitude_rad *= s.amplitude_rad / largest;
        }
        excitation.peaks = excitation.scan_peaks();
        excitation.check_demand()?;
        Ok(excitation)
    }

    /// Extremes over the whole path (from a scan every 0.5 ms at construction).
    pub fn peaks(&self) -> Peaks {
        self.peaks
    }

    /// Upper bounds: [`Self::peaks`] widened by what can hide between the samples of its
    /// scan (`crate::demand`), given the derivatives of `theta = center + w m` bounded by
    /// Leibniz's rule from `|m^(j)| <= sum a_i w_i^j` and the septic fade's
    /// `|w^(j)| <= s^(j)max / fade^j`.
    pub(crate) fn demand(&self) -> Demand {
        let lines = &self.lines[..self.count];
        let m: [f64; 5] = std::array::from_fn(|j| {
            lines
                .iter()
                .map(|l| l.amplitude_rad * l.omega_rad_s.powi(j as i32))
                .sum()
        });
        let [_, d1, d2, d3, d4] = product_bounds(septic_weight_bounds(self.fade_s), m);
        let mut peaks = self.peaks;
        widen(&mut peaks, SCAN_STEP_S, [d2, d3, d4]);
        Demand {
            peaks,
            derivatives: [d1, d2, d3, d4],
        }
    }

    /// The frequencies in the multi-sine, Hz, lowest first.
    pub fn frequencies_hz(&self) -> impl Iterator<Item = f64> + '_ {
        self.lines[..self.count].iter().map(|l| l.omega_rad_s / TAU)
    }

    /// The multi-sine `m` and its first three derivatives at `t_s`.
    fn multisine(&self, t_s: f64) -> [f64; 4] {
        // All lines are harmonics of the fundamental: reduce to one period (fmod is exact).
        let t_s = t_s % self.period_s;
        let mut m = [0.0; 4];
        for line in &self.lines[..self.count] {
            let w = line.omega_rad_s;
            let a = line.amplitude_rad;
            let (s, c) = (w * t_s + line.phase_rad).sin_cos();
            m[0] += a * s;
            m[1] += a * w * c;
            m[2] -= a * w * w * s;
            m[3] -= a * w * w * w * c;
        }
        m
    }

    /// The largest |m| over one period, from a scan every [`SCAN_STEP_S`].
    fn largest_deviation_rad(&self) -> f64 {
        let steps = (self.period_s / SCAN_STEP_S).ceil() as usize;
        (0..steps)
            .map(|i| self.multisine(i as f64 * SCAN_STEP_S)[0].abs())
            .fold(0.0, f64::max)
    }

    /// Peaks over the fade-in, one steady period and the fade-out: the rest repeats.
    fn scan_peaks(&self) -> Peaks {
        let mut peaks = Peaks::empty();
        let fade_out_s = self.duration_s - self.fade_s;
        let spans = [
            (0.0, self.fade_s + self.period_s),
            (fade_out_s, self.duration_s),
        ];
        for (start_s, end_s) in spans {
            let steps = ((end_s - start_s) / SCAN_STEP_S).ceil() as usize;
            for i in 0..=steps {
                let t = (start_s + i as f64 * SCAN_STEP_S).min(end_s);
                let r = self.sample(t);
                peaks.include_angle(r.pos_rad);
                peaks.include_velocity(r.vel_rad_s, t);
                peaks.include_acceleration(r.acc_rad_s2, t);
            }
        }
        peaks
    }

    /// Refuses an excitation faster than the caps.
    fn check_demand(&self) -> Result<(), Invalid> {
        let p = &self.peaks;
        if p.velocity_rad_s > EXCITATION_VELOCITY_MAX_RAD_S {
            return Err(Invalid::new(
                "amplitude_rad",
                format!(
                    "needs a peak speed of {:.3} rad/s at t = {:.3} s, over the \
                     {EXCITATION_VELOCITY_MAX_RAD_S} rad/s an excitation may demand: lower \
                     the amplitude or the highest frequency, or lengthen the fade",
                    p.velocity_rad_s, p.velocity_at_s
                ),
            ));
        }
        if p.acceleration_rad_s2 > EXCITATION_ACCELERATION_MAX_RAD_S2 {
            return Err(Invalid::new(
                "amplitude_rad",
                format!(
                    "needs a peak acceleration of {:.2} rad/s^2 at t = {:.3} s, over the \
                     {EXCITATION_ACCELERATION_MAX_RAD_S2} rad/s^2 an excitation may demand: \
                     lower the amplitude or the highest frequency",
                    p.acceleration_rad_s2, p.acceleration_at_s
                ),
            ));
        }
        Ok(())
    }

    /// The fade weight `w` and its derivatives at `t_s` (`t_s < duration_s`).
    fn envelope(&self, t_s: f64) -> RefSample {
        let fade_out_s = self.duration_s - self.fade_s;
        if t_s < self.fade_s {
            to_sample(
                Shape::Septic.eval(t_s * self.inv_fade_s),
                0.0,
                1.0,
                self.inv_fade_s,
            )
        } else if t_s > fade_out_s {
            let x = (self.duration_s - t_s) * self.inv_fade_s;
            to_sample(Shape::Septic.eval(x), 0.0, 1.0, -self.inv_fade_s)
        } else {
            RefSample::at_rest(1.0)
        }
    }
}

impl Trajectory for Excitation {
    fn sample(&self, t_s: f64) -> RefSample {
        let t_s = domain_time(t_s);
        if t_s >= self.duration_s {
            return RefSample::at_rest(self.center_rad);
        }
        let w = self.envelope(t_s);
        let m = self.multisine(t_s);
        RefSample {
            pos_rad: self.center_rad + w.pos_rad * m[0],
            vel_rad_s: w.vel_rad_s * m[0] + w.pos_rad * m[1],
            acc_rad_s2: w.acc_rad_s2 * m[0] + 2.0 * w.vel_rad_s * m[1] + w.pos_rad * m[2],
            jerk_rad_s3: w.jerk_rad_s3 * m[0]
                + 3.0 * w.acc_rad_s2 * m[1]
                + 3.0 * w.vel_rad_s * m[2]
                + w.pos_rad * m[3],
        }
    }

    /// The whole excitation, fades included.
    fn nominal_duration_s(&self) -> f64 {
        self.duration_s
    }
}

/// The lines before scaling: harmonics of `f0` log-spaced up to `f_max`, amplitude `1/k`,
/// Schroeder phases. Returns the lines and how many are used.
fn schroeder_lines(f0_hz: f64, f_max_hz: f64) -> ([Line; LINES], usize) {
    let top = (f_max_hz / f0_hz).round().max(2.0);
    let mut harmonics = [0.0; LINES];
    let mut count = 0;
    for i in 0..LINES {
        let k = top.powf(i as f64 / (LINES - 1) as f64).round();
        if count == 0 || k > harmonics[count - 1] {
            harmonics[count] = k;
            count += 1;
        }
    }
    let harmonics = &harmonics[..count];
    let total_power: f64 = harmonics.iter().map(|k| 1.0 / (k * k)).sum();
    let mut lines = [Line::default(); LINES];
    for (i, &k) in harmonics.iter().enumerate() {
        let phase: f64 = harmonics[..i]
            .iter()
            .map(|&kl| (k - kl) * (1.0 / (kl * kl)) / total_power)
            .sum();
        lines[i] = Line {
            omega_rad_s: TAU * f0_hz * k,
            amplitude_rad: 1.0 / k,
            phase_rad: (-TAU * phase) % TAU,
        };
    }
    (lines, count)
}
