//! The supervisor's watch over the control thread, through the `rt::STALL` fault
//! injection (test builds only).

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use super::*;

/// A sim-backend daemon in `dir`, without a socket client or a timed run.
fn daemon(dir: &Path) -> Daemon {
    let path = dir.join("ehsd.toml");
    std::fs::write(
        &path,
        format!(
            "[bus]\nbackend = \"sim\"\n[safety]\nblack_box_dir = \"{d}/blackbox\"\n\
             [realtime]\non_gate_failure = \"degraded\"\nmax_consecutive_overruns = 1000\n\
             [daemon]\nsocket_path = \"{d}/ehsd.sock\"\n",
            d = dir.display()
        ),
    )
    .unwrap();
    let config = LoadedConfig::load(&path).unwrap();
    let options = RunOptions {
        config_path: path,
        duration_s: None,
        live: false,
        plots: None,
        mcap: None,
        summary: None,
    };
    Daemon::start(config, options).unwrap()
}

/// Drains every 10 ms until the drain fails or `wait` passes: the error, if any.
fn drain_until_error(d: &mut Daemon, wait: Duration) -> Option<anyhow::Error> {
    let deadline = Instant::now() + wait;
    while Instant::now() < deadline {
        if let Err(e) = d.drain() {
            return Some(e);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

#[test]
fn a_stalled_control_thread_ends_the_supervisor() {
    let dir = tempfile::tempdir().unwrap();
    let mut d = daemon(dir.path());
    // Running: the heartbeat moves and the drain is content.
    assert!(drain_until_error(&mut d, Duration::from_secs(1)).is_none());
    assert!(d.shared.heartbeat.load(Ordering::Acquire) > 0);
    rt::STALL.store(true, Ordering::Release);
    let e = drain_until_error(&mut d, Duration::from_secs(30));
    rt::STALL.store(false, Ordering::Release);
    let e = e.expect("the stall was not noticed");
    assert!(
        format!("{e:#}").contains("the control thread stalled: no heartbeat for"),
        "{e:#}"
    );
    // The thread was stalled, not gone; once it moves again it stops as asked.
    assert!(d.control.as_ref().is_some_and(|t| !t.is_finished()));
    let stalled_at = d.shared.heartbeat.load(Ordering::Acquire);
    while d.shared.heartbeat.load(Ordering::Acquire) == stalled_at {
        std::thread::sleep(Duration::from_millis(1));
    }
    d.heartbeat.seen = Instant::now();
    let summary = d.shutdown().unwrap();
    assert_eq!(summary.final_state, StateCode::Disabled);
}
