//! Human-readable output: status as aligned `key: value` lines, telemetry as columns.

use std::fmt::Write as _;

use ehs_safety::LimitsParams;
use ehs_socket::{FaultInfo, JointStatus, Percentiles, Status, TelemetryLine, WarningInfo};
use ehs_telemetry::{Estimates, LINE_COLUMNS, LINE_LEN, LineValue};

use crate::printable::printable;

/// Column titles for [`telemetry_row`]: the line's keys (`ehs_telemetry::LINE_COLUMNS`).
pub fn telemetry_header() -> String {
    columns(LINE_COLUMNS.map(|c| c.name))
}

/// One telemetry sample under [`telemetry_header`] (the daemon's text escaped).
pub fn telemetry_row(t: &TelemetryLine) -> String {
    let values = t.values();
    let cells = std::array::from_fn::<_, LINE_LEN, _>(|i| match values[i] {
        LineValue::Num(x) => num(x, LINE_COLUMNS[i].decimals),
        LineValue::Text(name) => name.to_owned(),
    });
    printable(&columns(cells)).into_owned()
}

/// `cells` in the line's columns: each at its width, right-aligned after one space, a
/// name left-aligned after two (the first column without a separator).
fn columns<S: AsRef<str>>(cells: [S; LINE_LEN]) -> String {
    let mut row = String::new();
    for (i, (c, cell)) in LINE_COLUMNS.iter().zip(&cells).enumerate() {
        let (cell, width) = (cell.as_ref(), c.width);
        let sep = match (i, c.left) {
            (0, _) => "",
            (_, true) => "  ",
            (_, false) => " ",
        };
        // Writing to a String cannot fail.
        let _ = if c.left {
            write!(row, "{sep}{cell:<width$}")
        } else {
            write!(row, "{sep}{cell:>width$}")
        };
    }
    row
}

/// The status report, one `key: value` line per field, values aligned (the daemon's
/// text escaped).
pub fn status(s: &Status) -> String {
    let rows = [
        ("state", s.state.name().into()),
        (
            "fault",
            s.fault.as_ref().map_or_else(|| "none".into(), fault),
        ),
        (
            "degraded",
            if s.degraded {
                "yes (see the ehsd log)"
            } else {
                "no"
            }
            .into(),
        ),
        ("uptime", measure(s.uptime_s, 1, "s")),
        ("cycles", s.cycles.to_string()),
        ("overruns", s.overruns.to_string()),
        ("trajectory", s.trajectory.clone()),
        ("config", s.config_path.clone()),
        (
            "config sha256",
            if s.config_sha256.is_empty() {
                "n/a".into()
            } else {
                s.config_sha256.clone()
            },
        ),
        ("limits", limits(s.limits.as_ref())),
        (
            "last reload",
            s.last_reload.clone().unwrap_or_else(|| "never".into()),
        ),
        ("wakeup latency", summary(&s.wakeup_latency_us)),
        ("exec time", summary(&s.exec_time_us)),
        ("angle", measure(s.theta_deg, 2, "deg")),
        ("reference", measure(s.ref_deg, 2, "deg")),
        ("current", measure(s.current_ma, 2, "mA")),
        ("divergence", measure(s.divergence_deg, 4, "deg")),
    ];
    let several = s.joints.len() > 1;
    let joint_rows = s
        .joints
        .iter()
        .filter(|_| several)
        .map(|j| ("joint", joint(j)));
    let bus_rows = s.buses.iter().map(|b| ("bus", b.describe()));
    let rows = rows
        .into_iter()
        .chain(joint_rows)
        .chain(bus_rows)
        .chain(estimate_rows(&s.estimates))
        .chain([("warnings", warnings(&s.warnings))]);
    let rows: Vec<(&str, String)> = rows.collect();
    let width = rows.iter().map(|(key, _)| key.len() + 1).max().unwrap_or(0);
    let mut text = String::new();
    for (key, value) in rows {
        // Writing to a String cannot fail.
        let _ = writeln!(text, "{:<width$} {}", format!("{key}:"), printable(&value));
    }
    text
}

/// One joint on one line: name, state (and fault), angle, reference, error, current.
fn joint(j: &JointStatus) -> String {
    let fault = j
        .fault
        .as_ref()
        .map_or_else(String::new, |f| format!(" ({})", fault(f)));
    format!(
        "{} {}{fault}  trajectory {}  angle {}  reference {}  error {}  current {}",
        j.name,
        j.state.name(),
        j.trajectory,
        measure(j.theta_deg, 2, "deg"),
        measure(j.ref_deg, 2, "deg"),
        measure(j.error_deg, 4, "deg"),
        measure(j.current_ma, 2, "mA"),
    )
}

/// The online estimates, one row each.
fn estimate_rows(e: &Estimates) -> [(&'static str, String); 8] {
    let mut dead_time = measure(e.dead_time_s, 3, "s");
    if e.dead_time_at_limit {
        dead_time.push_str(" (at the end of its search band)");
    }
    [
        ("dead time est", dead_time),
        ("flow gain est", measure(e.flow_gain_ratio, 3, "x model")),
        ("supply est", measure(e.supply_pa * 1e-6, 2, "MPa")),
        ("inertia est", measure(e.inertia_kg_m2, 3, "kg m^2")),
        ("damping est", measure(e.damping_nm_s_rad, 3, "N m s/rad")),
        ("gravity est", measure(e.gravity_torque_nm, 2, "N m")),
        ("ext torque est", measure(e.external_torque_nm, 2, "N m")),
        (
            "implausible",
            e.implausible
                .map_or_else(|| "none".into(), |i| i.to_string()),
        ),
    ]
}

/// The limits in force on one line, in the configuration's units, or `n/a`.
fn limits(l: Option<&LimitsParams>) -> String {
    l.map_or_else(
        || "n/a".into(),
        |l| {
            format!(
                "soft {} to {} deg, hard {} to {} deg, speed {} rad/s, pressure {} MPa, \
                 torque {} N m, current {} mA, slew {} A/s",
                l.angle_soft_min_deg,
                l.angle_soft_max_deg,
                l.angle_hard_min_deg,
                l.angle_hard_max_deg,
                l.velocity_max_rad_s,
                l.pressure_max_pa * 1e-6,
                l.torque_max_nm,
                l.current_max_a * 1e3,
                l.current_slew_a_per_s
            )
        },
    )
}

/// `W201 DeadTimeOutsideBand: ...`, `; `-separated, or `none`.
fn warnings(w: &[WarningInfo]) -> String {
    if w.is_empty() {
        return "none".into();
    }
    let each: Vec<String> = w
        .iter()
        .map(|w| format!("W{} {}: {}", w.code, w.kind, w.message))
        .collect();
    each.join("; ")
}

/// `E302 VelocityLimit (category 1): joint speed beyond its limit [value 4.5]`.
fn fault(f: &FaultInfo) -> String {
    let mut text = format!(
        "E{} {} (category {}): {}",
        f.code, f.kind, f.category, f.reason
    );
    if let Some(value) = f.value.filter(|v| v.is_finite()) {
        let _ = write!(text, " [value {value}]");
    }
    text
}

fn summary(s: &Percentiles) -> String {
    format!(
        "p50 {}  p99 {}  p99.9 {}  max {} us",
        num(s.p50, 1),
        num(s.p99, 1),
        num(s.p999, 1),
        num(s.max, 1)
    )
}

/// `x` with `decimals` decimals and its unit, or `n/a` when it is not finite.
fn measure(x: f64, decimals: usize, unit: &str) -> String {
    if x.is_finite() {
        format!("{x:.decimals$} {unit}")
    } else {
        "n/a".into()
    }
}

/// `x` with `decimals` decimals, or `n/a` when it is not finite (unavailable).
fn num(x: f64, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
    } else {
        "n/a".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_status() -> Status {
        let summary = Percentiles {
            p50: 8.3,
            p99: 21.0,
            p999: 35.5,
            max: 60.0,
        };
        Status {
            state: ehs_telemetry::StateCode::Faulted,
            fault: Some(FaultInfo {
                joint: "hip".into(),
                code: 302,
                kind: "VelocityLimit".into(),
                category: 1,
                reason: "joint speed beyond its limit".into(),
                value: Some(4.5),
            }),
            degraded: false,
            uptime_s: 3600.04,
            cycles: 3_600_040,
            overruns: 2,
            trajectory: "gait".into(),
            config_path: "/etc/ehsd/ehsd.toml".into(),
            last_reload: None,
            wakeup_latency_us: summary,
            exec_time_us: summary,
            theta_deg: 12.345,
            ref_deg: f64::NAN,
            current_ma: -1.5,
            divergence_deg: 0.0123,
            estimates: Estimates {
                dead_time_s: 0.112,
                dead_time_at_limit: true,
                flow_gain_ratio: -0.8304,
                supply_pa: 10.8e6,
                inertia_kg_m2: 1.2,
                damping_nm_s_rad: 4.0,
                gravity_torque_nm: 23.5,
                external_torque_nm: -0.25,
                implausible: Some(ehs_telemetry::Implausible::FlowGain(-0.8304)),
            },
            warnings: vec![WarningInfo {
                code: 202,
                kind: "DeadTimeAtSearchLimit".into(),
                message: "dead-time estimate 0.112 s at the end of its search band".into(),
            }],
            limits: Some(ehs_safety::LimitsParams::default()),
            config_sha256: "ab12".into(),
            joints: Vec::new(),
            buses: Vec::new(),
        }
    }

    #[test]
    fn status_is_aligned_key_value_lines() {
        let text = status(&sample_status());
        let expected = "\
state:          faulted
fault:          E302 VelocityLimit (category 1): joint speed beyond its limit [value 4.5]
degraded:       no
uptime:         3600.0 s
cycles:         3600040
overruns:       2
trajectory:     gait
config:         /etc/ehsd/ehsd.toml
config sha256:  ab12
limits:         soft -20 to 45 deg, hard -30 to 60 deg, speed 5 rad/s, pressure 11 MPa, torque 100 N m, current 10 mA, slew 5 A/s
last reload:    never
wakeup latency: p50 8.3  p99 21.0  p99.9 35.5  max 60.0 us
exec time:      p50 8.3  p99 21.0  p99.9 35.5  max 60.0 us
angle:          12.35 deg
reference:      n/a
current:        -1.50 mA
divergence:     0.0123 deg
dead time est:  0.112 s (at the end of its search band)
flow gain est:  -0.830 x model
supply est:     10.80 MPa
inertia est:    1.200 kg m^2
damping est:    4.000 N m s/rad
gravity est:    23.50 N m
ext torque est: -0.25 N m
implausible:    flow gain -0.830 of the model's
warnings:       W202 DeadTimeAtSearchLimit: dead-time estimate 0.112 s at the end of its search band
";
        assert_eq!(text, expected);
    }

    #[test]
    fn control_characters_from_the_daemon_are_escaped() {
        let mut s = sample_status();
        s.trajectory = "gait\n\u{1b}[2Jstate:".into();
        s.warnings[0].message = "\u{9b}31mred".into();
        let text = status(&s);
        assert!(
            text.contains("\ntrajectory:     gait\\x0a\\x1b[2Jstate:\n"),
            "{text}"
        );
        assert!(text.contains("W202 DeadTimeAtSearchLimit: \\u{9b}31mred\n"));
        assert!(!text.chars().any(|c| c.is_control() && c != '\n'));
    }

    #[test]
    fn telemetry_rows_line_up_with_the_header() {
        let row = telemetry_row(&TelemetryLine {
            t_s: 1.5,
            state: ehs_telemetry::StateCode::Running,
            theta_deg: 10.0,
            ref_deg: 10.25,
            current_ma: 3.5,
            pl_mpa: f64::NAN,
            latency_us: 7.0,
            exec_us: 30.0,
            divergence_deg: 0.01,
            dead_time_est_s: 0.107,
        });
        assert_eq!(
            telemetry_header(),
            "      t_s  state       theta_deg    ref_deg  current_ma   pl_mpa  latency_us  \
             exec_us  divergence_deg  dead_time_est_s"
        );
        assert_eq!(row.len(), telemetry_header().len());
        assert!(row.contains("running"));
        assert!(row.contains("n/a"));
        assert!(row.trim_start().starts_with("1.500"));
        assert!(row.ends_with(" 0.107"), "{row}");
    }
}
