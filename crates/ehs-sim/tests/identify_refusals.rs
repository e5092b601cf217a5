//! `ehs-sim identify` refuses what no rig can log, at its line, before any fit; no input
//! makes a fit run unbounded; and a model that replays the log worse than the input
//! config is not written unless `--accept-worse`.

mod common;

use std::path::{Path, PathBuf};

use common::{ehs_sim, ok};
use ehs_sim::identify::log::{Log, LogFormat, Segment};
use ehs_sim::identify::progress::Progress;
use ehs_sim::identify::{dead_time, mechanics};

/// Data rows of the synthetic log (6 s at 1 kHz).
const ROWS: usize = 6000;
const HEADER: [&str; 4] = ["t_s", "current_a", "theta_meas_rad", "pl_pa"];

/// The fields of a plausible log: a 0.5 Hz swing of 0.1 rad, 1 ms apart.
fn rows(period_s: f64) -> Vec<[String; 4]> {
    (0..ROWS)
        .map(|k| {
            let t = k as f64 * period_s;
            let phase = std::f64::consts::TAU * 0.5 * t;
            [
                format!("{t}"),
                format!("{}", 1e-3 * phase.cos()),
                format!("{}", 0.2 + 0.1 * phase.sin()),
                format!("{}", 4e5 + 1e5 * phase.sin()),
            ]
        })
        .collect()
}

/// Writes `rows` as `name` with line ends `end`.
fn write(dir: &Path, name: &str, rows: &[[String; 4]], end: &str) -> PathBuf {
    let mut text = HEADER.join(",") + end;
    for r in rows {
        text += &(r.join(",") + end);
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs identify on `log` (with `extra` arguments), requires it to fail without writing,
/// and returns its error line.
fn refusal(log: &Path, extra: &[&str]) -> String {
    let out = log.with_extension("toml");
    let mut args = vec![
        "identify",
        "--input",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let run = ehs_sim(&args);
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(!run.status.success(), "accepted: {err}");
    assert!(!out.exists(), "nothing is written for a refused log");
    let last = err.lines().last().unwrap_or_default().to_owned();
    assert!(last.starts_with("ehs-sim: error: "), "{err}");
    last
}

/// The log with field `column` of data row `row` (0 = the first after the header, on
/// line 2) set to `value`, refused: the error line.
fn refused_with(dir: &Path, row: usize, column: usize, value: &str) -> String {
    let mut r = rows(1e-3);
    r[row][column] = value.to_owned();
    let name = format!("{}-{row}-{value}.csv", HEADER[column]);
    refusal(&write(dir, &name, &r, "\n"), &[])
}

#[test]
fn a_huge_load_pressure_is_refused_at_its_line_as_an_editor_counts_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = rows(1e-3);
    // Python's csv row 5000 (the header is row 0): line 5001; written with \r\n as
    // Python's csv module writes.
    r[4999][3] = "1e150".into();
    let log = write(dir.path(), "bad.csv", &r, "\r\n");
    let e = refusal(&log, &[]);
    let want = format!("{}:5001: pl_pa 1e150 Pa is beyond 1e8 Pa", log.display());
    assert!(e.contains(&want), "{e}");
    assert!(e.contains("supply pressure Ps"), "{e}");
}

#[test]
fn a_huge_current_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let e = refused_with(dir.path(), 100, 1, "-1e300");
    assert!(
        e.contains(":102: current_a -1e300 A is beyond 1e-1 A (10 x the config's rated_current)"),
        "{e}"
    );
    // Just beyond ten times the rated current (10 mA).
    let e = refused_with(dir.path(), 0, 1, "0.1001");
    assert!(e.contains(":2: current_a 1.001e-1 A is beyond"), "{e}");
}

#[test]
fn a_nan_or_an_infinity_is_refused_in_an_ehs_sim_log() {
    let dir = tempfile::tempdir().unwrap();
    let e = refused_with(dir.path(), 10, 3, "NaN");
    assert!(e.contains(":12: pl_pa must be finite, got NaN"), "{e}");
    let e = refused_with(dir.path(), 20, 2, "-inf");
    assert!(
        e.contains(":22: theta_meas_rad must be finite, got -inf"),
        "{e}"
    );
    let e = refused_with(dir.path(), 30, 0, "inf");
    assert!(e.contains(":32: t_s must be finite, got inf"), "{e}");
}

#[test]
fn time_going_backwards_or_beyond_its_bound_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let e = refused_with(dir.path(), 3000, 0, "1.5");
    assert!(
        e.contains(":3002: t_s not increasing (1.5 s after 2.999 s)"),
        "{e}"
    );
    let mut r = rows(1e-3);
    r[2000][0] = r[1999][0].clone();
    let e = refusal(&write(dir.path(), "twice.csv", &r, "\n"), &[]);
    assert!(e.contains(":2002: t_s not increasing"), "{e}");
    let e = refused_with(dir.path(), ROWS - 1, 0, "1e12");
    assert!(
        e.contains(&format!(":{}: t_s 1e12 s is beyond 1e9 s", ROWS + 1)),
        "{e}"
    );
}

#[test]
fn an_angle_or_a_speed_no_joint_can_have_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let e = refused_with(dir.path(), 7, 2, "400");
    assert!(e.contains(":9: theta_meas_rad 4e2 rad is beyond"), "{e}");
    assert!(e.contains("hard angle limit"), "{e}");
    // Within the angle's bound, but 1 rad in a millisecond.
    let e = refused_with(dir.path(), 500, 2, "1.2");
    assert!(e.contains(":502: theta_meas_rad 1.2e0 rad after"), "{e}");
    assert!(e.contains("no-load speed"), "{e}");
}

#[test]
fn a_period_outside_the_range_read_or_a_scan_too_long_for_it_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let slow = write(dir.path(), "slow.csv", &rows(0.02), "\n");
    let e = refusal(&slow, &[]);
    assert!(
        e.contains(":3: time step 2e-2 s: the log's period (its median time step) is"),
        "{e}"
    );
    assert!(e.contains("outside the 1e-4 .. 1e-2 s read"), "{e}");
    let fast = write(dir.path(), "fast.csv", &rows(1e-4), "\n");
    let e = refusal(&fast, &["--dead-time-max-s", "1"]);
    assert!(
        e.contains("is 10001 periods of") && e.contains("more than the 2001 scanned"),
        "{e}"
    );
}

/// The log that made identify loop before the bounds: one load pressure of 1e150,
/// given to the fits directly (no reader in the way).
fn log_with_one_huge_pressure() -> Log {
    let mut seg = Segment {
        first_line: 2,
        ..Segment::default()
    };
    for r in rows(1e-3) {
        let v: Vec<f64> = r.iter().map(|f| f.parse().unwrap()).collect();
        seg.t_s.push(v[0]);
        seg.current_a.push(v[1]);
        seg.theta_rad.push(v[2]);
        seg.pl_pa.push(v[3]);
    }
    seg.pl_pa[4999] = 1e150;
    Log {
        path: "huge.csv".into(),
        format: LogFormat::Sim,
        period_s: 1e-3,
        segments: vec![seg],
        rows: ROWS,
        skipped_rows: 0,
    }
}

#[test]
fn the_fits_end_on_numbers_near_overflow() {
    // This did not return before: the scan's normal equations overflowed to inf, their
    // scaling made NaN of it, and nalgebra's svd sweeps until it converges, on NaN never.
    // Now non-finite sums are no candidate and every SVD stops after
    // lsq::MAX_SVD_ITERATIONS sweeps.
    let log = log_with_one_huge_pressure();
    let plant = ehs_model::PlantParams::default();
    let range = dead_time::ScanRange {
        n_min: 0,
        n_max: 200,
    };
    let press = dead_time::identify(&log, &plant, range, &Progress::Silent);
    assert!(press.is_none(), "no candidate fits numbers that overflow");
    let nominal = mechanics::Nominal {
        a1r_m3_rad: plant.derived().a1r,
        j_kg_m2: plant.J,
        b_nm_s_rad: plant.B,
        gravity_torque_nm: plant.gravity_torque,
    };
    let mech = mechanics::identify(&log, &nominal).expect("the mechanics are solved");
    // The spike is no mechanics: every group is held, none determined from it.
    assert!(
        mech.groups.iter().all(|g| !g.determined),
        "{:?}",
        mech.groups
    );
}

/// A base config whose valve lag (10 ms, a fourth state) the identification does not
/// model: it reads the lag as dead time and bends the load-pressure groups to fit it,
/// while the base config is the rig itself.
const LAGGED: &str = "[plant]\ndead_time_s = 0.1\nvalve_lag = true\ntau_v = 0.01\n";

#[test]
fn a_model_that_replays_worse_than_the_nominal_is_refused_unless_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("base.toml");
    std::fs::write(&base, LAGGED).unwrap();
    let runs = dir.path().join("runs");
    let base_s = base.to_str().unwrap();
    ok(&[
        "compare",
        "--trajectory",
        "excitation",
        "--controllers",
        "smc-sp",
        "--delays",
        "0.1",
        "--duration",
        "12",
        "--plant",
        base_s,
        "--config",
        base_s,
        "--out",
        runs.to_str().unwrap(),
    ]);
    let log = runs.join("smc-sp_excitation_d0.100.csv");
    let out = dir.path().join("identified.toml");
    let identify = |extra: &[&str]| {
        let mut args = vec![
            "identify",
            "--input",
            log.to_str().unwrap(),
            "--config",
            base_s,
            "--out",
            out.to_str().unwrap(),
            "--dead-time-max-s",
            "0.13",
        ];
        args.extend_from_slice(extra);
        ehs_sim(&args)
    };
    let run = identify(&[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && !out.exists(), "{err}");
    let last = err.lines().last().unwrap();
    assert!(
        last.contains("the identified model replays the log worse than the nominal one: angle RMS"),
        "{err}"
    );
    assert!(last.contains("--accept-worse"), "{last}");
    // Both figures, as the report gives them, the identified one larger.
    let report = String::from_utf8_lossy(&run.stdout);
    let figure = |name: &str| -> f64 {
        let line = report
            .lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap();
        line.split_whitespace().nth(3).unwrap().parse().unwrap()
    };
    let (nominal, identified) = (figure("nominal "), figure("identified "));
    assert!(identified > nominal, "{report}");
    assert!(
        last.contains(&format!(
            "angle RMS {identified:.4} deg against {nominal:.4} deg"
        )),
        "{last}\n{report}"
    );

    let run = identify(&["--accept-worse"]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(err.contains("written as --accept-worse asks"), "{err}");
    ehs_config::Config::load(&out).expect("the accepted config is written and loads");
}
