//! Recorded or hand-made angle paths loaded from CSV.

use std::io::Read;
use std::path::Path;

use crate::csv_read::{MAX_FILE_BYTES, Rows, read_capped, read_rows, too_large};
use crate::demand::Demand;
use crate::error::{Invalid, at_least};
use crate::limits::Peaks;
use crate::pchip::Pchip;
use crate::poly::{self, to_sample};
use crate::smooth::{Piece, higher_peaks, peaks, smooth};
use crate::{MIN_TRANSITION_S, PathLimits, RefSample, Trajectory, TrajectoryError, domain_time};

/// Widest smoothing half-width, s.
const MAX_SMOOTHING_S: f64 = 1.0;
/// Margin on a time scale so that the slowed path is within the limits after rounding.
const SCALE_MARGIN: f64 = 1.0 + 1e-9;

/// How a CSV path is built and checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CsvOptions {
    /// What the path may demand; checked while the file is read and once it is built.
    pub limits: PathLimits,
    /// Opt-in: a path faster than the speed or acceleration limit is slowed down
    /// uniformly (by the smallest factor that fits both) instead of refused.
    pub time_scale: bool,
    /// Half-width of the triangular smoothing kernel, s, in [1 ms, 1 s].
    pub smoothing_s: f64,
}

impl CsvOptions {
    /// Checks the limits ([`PathLimits::validate`]) and the smoothing range.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.limits.validate()?;
        at_least("smoothing_s", self.smoothing_s, MIN_TRANSITION_S)?;
        if self.smoothing_s > MAX_SMOOTHING_S {
            return Err(Invalid::new(
                "smoothing_s",
                format!("must be <= {MAX_SMOOTHING_S}, got {}", self.smoothing_s),
            ));
        }
        Ok(())
    }
}

impl Default for CsvOptions {
    /// [`PathLimits::default`], no time scaling, 50 ms smoothing.
    fn default() -> Self {
        Self {
            limits: PathLimits::default(),
            time_scale: false,
            smoothing_s: 0.05,
        }
    }
}

/// A path through CSV samples `time_s,angle_rad` that stays within the samples' range and
/// has three continuous derivatives.
///
/// The samples are joined by the monotone piecewise-cubic interpolant of Fritsch and
/// Carlson (each interval monotone between its samples, slope zero at every local extremum
/// and at both ends), which is C1 and never overshoots. That curve is then averaged over a
/// moving window with the triangular kernel of half-width `w = smoothing_s`: the average
/// of a C1 curve over such a window is C3, a weighted average never leaves the curve's
/// range, and a hold in the file stays a hold. The result is kept exactly, as piecewise
/// quintics. So the path never leaves [min, max] of the samples (beyond rounding), and at
/// a corner of the samples it rounds the corner over `2 w`.
///
/// Timing: the path runs `w` late (at `t` it is the smoothed file path at `t - w`), so it
/// starts at rest at the first sample at `t = 0` and holds the last sample, at rest, from
/// [`Trajectory::nominal_duration_s`] `= t_last + 2 w` on. With time scaling by `s`, every
/// time is multiplied by `s`.
///
/// Checks (see [`CsvOptions`]): the file is at most 32 MiB and 250 000 rows; a header line
/// exactly `time_s,angle_rad` (spaces around fields allowed, UTF-8 BOM allowed), then at
/// least 2 rows of two numbers: times finite, `>= 0`, strictly increasing, at least 1 µs
/// apart, none beyond `max_duration_s`; angles finite, within ±120 deg and the limits'
/// band. Then the built path's peak speed and acceleration must be within the limits (or
/// are slowed down to them with `time_scale`), and its whole length within
/// `max_duration_s`. A refusal names the file, the line (for a speed or acceleration, the
/// sample nearest to the peak) and the reason. Blank lines are skipped; quoted fields
/// follow CSV rules; comments are not supported.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvPath {
    pieces: Vec<Piece>,
    first_s: f64,
    last_s: f64,
    start_rad: f64,
    end_rad: f64,
    delay_s: f64,
    inv_scale: f64,
    duration_s: f64,
    peaks: Peaks,
}

impl CsvPath {
    /// Reads and builds the CSV file at `path`; errors name the file (and the line).
    pub fn load(path: impl AsRef<Path>, options: &CsvOptions) -> Result<Self, TrajectoryError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let io = |error| TrajectoryError::Io {
            file: file.clone(),
            error,
        };
        let opened = std::fs::File::open(path).map_err(io)?;
        if opened.metadata().map_err(io)?.len() > MAX_FILE_BYTES {
            return Err(too_large(&file));
        }
        Self::from_reader(&file, opened, options)
    }

    /// Builds the path from CSV `data` (text or raw bytes); `source` names it in errors.
    pub fn parse(
        source: &str,
        data: impl AsRef<[u8]>,
        options: &CsvOptions,
    ) -> Result<Self, TrajectoryError> {
        options.validate()?;
        let data = data.as_ref();
        if data.len() as u64 > MAX_FILE_BYTES {
            return Err(too_large(source));
        }
        let rows = read_rows(source, data, &options.limits)?;
        Self::build(source, &rows, options)
    }

    /// Builds the path from CSV read from `reader` (at most 32 MiB of it is read);
    /// `source` names it in errors.
    pub fn from_reader(
        source: &str,
        reader: impl Read,
        options: &CsvOptions,
    ) -> Result<Self, TrajectoryError> {
        options.validate()?;
        let data = read_capped(source, reader)?;
        Self::parse(source, &data, options)
    }

    /// Extremes of the path: the samples' range (the path stays within it) and its exact
    /// peak speed and acceleration (after any time scaling).
    pub fn peaks(&self) -> Peaks {
        self.peaks
    }

    /// Refuses the path if the [`crate::Blend`] into it over `blend_s` from some angle in
    /// the band of `limits` would exceed their speed or acceleration (the check
    /// [`crate::TrajectorySpec::build_checked`] makes of a configured file, for a path
    /// that was uploaded rather than configured); the error names `blend_s`.
    pub fn check_blend(&self, blend_s: f64, limits: &PathLimits) -> Result<(), TrajectoryError> {
        match crate::demand::blend_excess(self, &self.demand(), blend_s, limits) {
            None => Ok(()),
            Some((from_rad, excess)) => Err(excess
                .named(
                    "blend_s",
                    format!(
                        "the blend from {:.2} deg into the uploaded path",
                        from_rad.to_degrees()
                    ),
                )
                .into()),
        }
    }

    /// Its [`Self::peaks`], exact, and its derivatives' peaks, exact too (after any time
    /// scaling).
    pub(crate) fn demand(&self) -> Demand {
        let (jerk, snap) = higher_peaks(&self.pieces);
        let s = self.inv_scale;
        Demand {
            peaks: self.peaks,
            derivatives: [
                self.peaks.velocity_rad_s,
                self.peaks.acceleration_rad_s2,
                jerk * s * s * s,
                snap * s * s * s * s,
            ],
        }
    }

    /// How many times slower than the file the path runs (1 unless time-scaled).
    pub fn time_scale(&self) -> f64 {
        1.0 / self.inv_scale
    }

    /// The smoothed path through checked rows, checked against the limits.
    fn build(source: &str, rows: &Rows, options: &CsvOptions) -> Result<Self, TrajectoryError> {
        let (times, angles) = (&rows.times_s, &rows.angles_rad);
        let w = options.smoothing_s;
        let f = Pchip::new(times, angles);
        let (pieces, last_s) = smooth(&f, times, w);
        // Peaks in file time, then in path time (delayed by w).
        let mut peaks = peaks(&pieces);
        peaks.velocity_at_s += w;
        peaks.acceleration_at_s += w;
        for &angle in angles {
            peaks.include_angle(angle);
        }
        let scale = required_scale(source, rows, &peaks, options)?;
        let n = times.len();
        let duration_s = (last_s + w) * scale;
        if duration_s > options.limits.max_duration_s {
            return Err(TrajectoryError::CsvLine {
                file: source.to_owned(),
                line: line_number(rows.lines[n - 1]),
                reason: format!(
                    "the path lasts {duration_s:.3} s (smoothing and time scale included), \
                     beyond the {} s a path may last (max_duration_s)",
                    options.limits.max_duration_s
                ),
            });
        }
        Ok(Self {
            first_s: times[0] - w,
            last_s,
            start_rad: angles[0],
            end_rad: angles[n - 1],
            delay_s: w,
            inv_scale: 1.0 / scale,
            duration_s,
            peaks: peaks.slowed(scale),
            pieces,
        })
    }
}

/// 1 if the path is within the speed and acceleration limits; otherwise the factor that
/// slows it down to them if time scaling is on, else the refusal at the line of the peak.
fn required_scale(
    source: &str,
    rows: &Rows,
    peaks: &Peaks,
    options: &CsvOptions,
) -> Result<f64, TrajectoryError> {
    let limits = &options.limits;
    let by_speed = peaks.velocity_rad_s / limits.velocity_max_rad_s;
    let by_acceleration = (peaks.acceleration_rad_s2 / limits.acceleration_max_rad_s2).sqrt();
    let need = by_speed.max(by_acceleration);
    if need <= 1.0 {
        return Ok(1.0);
    }
    if options.time_scale {
        return Ok(need * SCALE_MARGIN);
    }
    let (at_s, what) = if by_speed >= by_acceleration {
        (
            peaks.velocity_at_s,
            format!(
                "a speed of {:.3} rad/s, over velocity_max_rad_s = {} rad/s",
                peaks.velocity_rad_s, limits.velocity_max_rad_s
            ),
        )
    } else {
        (
            peaks.acceleration_at_s,
            format!(
                "an acceleration of {:.2} rad/s^2, over acceleration_max_rad_s2 = {} rad/s^2",
                peaks.acceleration_rad_s2, limits.acceleration_max_rad_s2
            ),
        )
    };
    // The sample nearest to the peak (path time is file time plus the smoothing delay).
    let file_s = at_s - options.smoothing_s;
    let after = rows.times_s.partition_point(|&t| t <= file_s);
    let nearest = match after {
        0 => 0,
        i if i == rows.times_s.len() => i - 1,
        i if file_s - rows.times_s[i - 1] <= rows.times_s[i] - file_s => i - 1,
        i => i,
    };
    Err(TrajectoryError::CsvLine {
        file: source.to_owned(),
        line: line_number(rows.lines[nearest]),
        reason: format!(
            "the path needs {what} at t = {at_s:.3} s; slow the file down, or enable time \
             scaling (`[reference] csv_time_scale = true`) to run it {need:.2} times slower"
        ),
    })
}

fn line_number(line: u64) -> usize {
    usize::try_from(line).unwrap_or(usize::MAX)
}

impl Trajectory for CsvPath {
    fn sample(&self, t_s: f64) -> RefSample {
        let u = domain_time(t_s) * self.inv_scale - self.delay_s;
        if u <= self.first_s {
            return RefSample::at_rest(self.start_rad);
        }
        if u >= self.last_s {
            return RefSample::at_rest(self.end_rad);
        }
        let started = self.pieces.partition_point(|p| p.start_s <= u);
        let Some(piece) = started.checked_sub(1).map(|i| &self.pieces[i]) else {
            return RefSample::at_rest(self.start_rad);
        };
        let x = (u - piece.start_s) * piece.inv_span_s;
        let mut c = [0.0; 8];
        c[..6].copy_from_slice(&piece.c);
        to_sample(
            poly::eval(&c, x),
            0.0,
            1.0,
            piece.inv_span_s * self.inv_scale,
        )
    }

    /// The last sample's time plus twice the smoothing half-width, times the time scale.
    fn nominal_duration_s(&self) -> f64 {
        self.duration_s
    }
}
