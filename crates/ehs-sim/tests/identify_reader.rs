//! identify's log reader on arbitrary numbers in any column: it never panics, and it
//! either accepts the log, with every value it keeps finite and within the config's
//! bounds, or refuses it naming the file and a line of it.

use std::path::Path;

use ehs_sim::identify::bounds::Bounds;
use ehs_sim::identify::log::{self, Log};
use proptest::prelude::*;

/// Data rows at most.
const MAX_ROWS: usize = 40;

/// A plausible field of `column` in data row `k`.
fn plausible(column: usize, k: usize) -> String {
    let v = match column {
        0 => k as f64 * 1e-3,
        1 => 1e-3,
        2 => 0.2 + 1e-4 * k as f64,
        _ => 4e5,
    };
    format!("{v}")
}

/// Any number: every f64 (NaN, infinities, subnormals, 1e308 included), printed plainly
/// or in exponent form, or one near a bound.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v}")),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        (-1.5f64..1.5).prop_map(|v| format!("{v}")),
        prop::sample::select(vec![0.0, -0.0, 0.1, 1e8, 1e9, 1e150, -1e150, 5e-324])
            .prop_map(|v| format!("{v}")),
    ]
}

/// Rows of the four columns identify reads: plausible, with up to `MAX_ROWS` fields
/// anywhere replaced by any number.
fn rows() -> impl Strategy<Value = Vec<Vec<String>>> {
    (2..=MAX_ROWS).prop_flat_map(|n| {
        let changes = prop::collection::vec((0..n, 0..4usize, number()), 0..=n);
        changes.prop_map(move |changes| {
            let mut rows: Vec<Vec<String>> = (0..n)
                .map(|k| (0..4).map(|c| plausible(c, k)).collect())
                .collect();
            for (k, c, v) in changes {
                rows[k][c] = v;
            }
            rows
        })
    })
}

/// Every kept value is finite and within `bounds`; times increase.
fn check_accepted(log: &Log, bounds: &Bounds) {
    let mut last = f64::NEG_INFINITY;
    for s in &log.segments {
        for k in 0..s.len() {
            assert!(s.t_s[k] > last, "time increases");
            last = s.t_s[k];
            assert!(s.current_a[k].abs() <= bounds.current_a);
            assert!(s.theta_rad[k].abs() <= bounds.theta_rad);
            assert!(s.pl_pa[k].abs() <= bounds.pl_pa);
        }
    }
    assert!(log.period_s.is_finite() && log.period_s > 0.0);
}

/// The line a refusal names: `PATH:LINE: ...`.
fn named_line(message: &str, path: &Path) -> Option<u64> {
    let rest = message.strip_prefix(&format!("{}:", path.display()))?;
    rest.split(':').next()?.parse().ok()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn the_reader_accepts_or_refuses_at_a_line_and_never_panics(
        rows in rows(),
        crlf in any::<bool>(),
        telemetry in any::<bool>(),
    ) {
        let end = if crlf { "\r\n" } else { "\n" };
        let mut text = if telemetry {
            format!("cycle,t_s,state,current_a,theta_meas_rad,pl_pa{end}")
        } else {
            format!("t_s,current_a,theta_meas_rad,pl_pa{end}")
        };
        for (k, r) in rows.iter().enumerate() {
            if telemetry {
                let state = if k % 5 == 4 { "armed" } else { "running" };
                text += &format!("{k},{},{state},{},{},{}{end}", r[0], r[1], r[2], r[3]);
            } else {
                text += &(r.join(",") + end);
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        std::fs::write(&path, &text).unwrap();
        let bounds = Bounds::of(&ehs_config::Config::default());
        match log::read(&path, &bounds, None) {
            Ok(log) => check_accepted(&log, &bounds),
            Err(e) => {
                let message = format!("{e:#}");
                let line = named_line(&message, &path);
                prop_assert!(
                    line.is_some_and(|l| (1..=rows.len() as u64 + 1).contains(&l)),
                    "no line of the file in: {message}"
                );
            }
        }
    }
}
