//! Gains that would destabilise the joint never reach it: the `ehsd` binary on
//! `config/sim.toml` refuses them on `reload` while running (the joint runs on, no
//! fault) and at start-up (exit status 78), by the closed-loop check on the
//! controller's own model (`ehs_control::check_gains`).

mod rig;

use ehs_socket::{Request, Response};
use rig::process::{Daemon, shipped_sim, status_when, timed};

/// Control periods the joint runs on after the refused reload (0.5 s at 1 kHz): the
/// wild gains would have made it chatter within 100.
const RUN_ON_CYCLES: u64 = 500;

/// The gains of the report: a valve chattering at its limits within 100 ms.
const WILD: &str = "[controller.smc]\nlambda1 = 1e8\nlambda2 = 1e5\nK = 1e8\nphi = 0\n";

#[test]
fn a_reload_of_destabilising_gains_while_running_is_refused_and_the_joint_runs_on() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("telemetry.csv").display().to_string();
    let cfg = shipped_sim(dir.path(), &csv, "");
    let d = Daemon::start(&cfg, dir.path().join("ehsd.sock"));
    d.wait_state("disabled");
    d.ok(Request::Arm);
    d.wait_state("armed");
    d.ok(Request::Start { trajectory: None });
    d.wait_state("running");
    shipped_sim(dir.path(), &csv, WILD);
    match d.request(Request::Reload) {
        Response::Error(e) => assert!(
            e.contains("reload refused") && e.contains("gains refused"),
            "{e}"
        ),
        other => panic!("destabilising gains accepted: {other:?}"),
    }
    let refused = d.status();
    let s = status_when(&d.socket, |s| s.cycles >= refused.cycles + RUN_ON_CYCLES);
    assert_eq!(s.state, "running", "{s:?}");
    assert_eq!(s.fault, None, "{s:?}");
    assert_eq!(s.last_reload, None, "{s:?}");
    assert!(d.terminate().success());
}

#[test]
fn destabilising_gains_are_refused_at_start_up() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("telemetry.csv").display().to_string();
    let cfg = shipped_sim(dir.path(), &csv, WILD);
    let (code, summary, log) = timed(&cfg, 3.0);
    assert_eq!(code, Some(78), "{log}");
    assert!(summary.is_null(), "no run, no summary: {summary}");
    let line = log
        .lines()
        .find(|l| l.starts_with("ehsd: error:"))
        .expect("error line");
    assert!(line.contains("[controller] gains refused"), "{line}");
    assert!(!std::path::Path::new(&csv).exists(), "started anyway");
}
