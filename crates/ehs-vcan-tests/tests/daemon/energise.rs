//! Getting one ehsd to drive the valve: arming and starting it through its
//! socket, and the black box of a run that faulted on the way.

use std::time::Duration;

use ehs_socket::Request;
use serde::Deserialize;

use crate::ehsd::{Ehsd, current_ma, cycles, describe, latched, state};
use crate::node::Plant;
use crate::setup::Setup;

/// The columns of ehsd's black box CSV (its rows are written by
/// `crates/ehsd/src/supervisor/sinks/row.rs`) shown for a run that faulted.
#[derive(Deserialize)]
struct BlackBoxRow {
    state: String,
    fault_code: String,
    current_a: f64,
    sensor_age_s: f64,
    latency_s: f64,
    exec_s: f64,
}

/// Control periods ehsd drives the valve before it is signalled (20 ms at
/// 1 kHz), by its own count.
const RUN_BEFORE_SIGNAL: u64 = 20;
/// The longest wait for ehsd to arm, or to run.
const WAIT: Duration = Duration::from_secs(10);

/// Starts ehs-node and ehsd, and drives ehsd through its socket to running
/// (`arm`, `start`, then [`RUN_BEFORE_SIGNAL`] periods with the valve
/// energised). Once: when ehsd faults on the way, the run is over before the
/// moment under test, and the error says what happened (ehsd's state, its
/// black box, the node's timing and last trips). That ehsd still drives the
/// node at the signal is checked on the node's trace
/// ([`deadman_trip`](crate::trips::deadman_trip)).
pub(crate) fn energise(setup: &Setup, tag: &str) -> Result<(Plant, Ehsd), String> {
    energise_with(setup, tag, Plant::spawn(setup, tag))
}

/// As [`energise`], with a node process already started (serving several
/// node ids, or with faults to inject).
pub(crate) fn energise_with(
    setup: &Setup,
    tag: &str,
    plant: Plant,
) -> Result<(Plant, Ehsd), String> {
    let ehsd = Ehsd::spawn(setup, tag);
    let fresh = ehsd.status();
    assert_eq!(state(&fresh), "disabled", "a freshly started ehsd: {fresh}");
    match drive(&ehsd) {
        Ok(()) => Ok((plant, ehsd)),
        Err(fault) => {
            let ctl = ehsd.request_times();
            let black_box = black_box(setup);
            drop(ehsd);
            Err(format!(
                "{fault} [{black_box}]; requests: {ctl}; {}",
                plant.diagnose()
            ))
        }
    }
}

/// What ehsd's newest black box (written on every fault) shows of the
/// periods before the fault: `state/fault, current mA, sensor age ms,
/// wake-up latency ms, exec ms` for the last few, for a run that faulted.
pub(crate) fn black_box(setup: &Setup) -> String {
    let dir = setup.path("blackbox");
    let newest = std::fs::read_dir(&dir).ok().and_then(|entries| {
        entries
            .filter_map(|e| e.ok())
            .filter_map(|e| Some((e.metadata().ok()?.modified().ok()?, e.path())))
            .max()
    });
    let Some((_, path)) = newest else {
        return "no black box".into();
    };
    // The newest may still be being written (or was cut by a SIGKILL): the
    // rows up to the first incomplete one.
    let rows: Vec<BlackBoxRow> = match csv::Reader::from_path(&path) {
        Ok(reader) => reader.into_deserialize().map_while(Result::ok).collect(),
        Err(e) => return format!("black box {}: {e}", path.display()),
    };
    let max_ms =
        |column: fn(&BlackBoxRow) -> f64| rows.iter().map(column).fold(0.0, f64::max) * 1e3;
    let last: Vec<String> = rows[rows.len().saturating_sub(8)..]
        .iter()
        .map(|r| {
            format!(
                "{}/{} {:.2} {:.1} {:.2} {:.2}",
                r.state,
                r.fault_code,
                r.current_a * 1e3,
                r.sensor_age_s * 1e3,
                r.latency_s * 1e3,
                r.exec_s * 1e3
            )
        })
        .collect();
    format!(
        "black box: {} periods, max wake-up latency {:.2} ms, max exec {:.2} ms; last (state/E, \
         mA, sensor age ms, latency ms, exec ms): {}",
        rows.len(),
        max_ms(|r| r.latency_s),
        max_ms(|r| r.exec_s),
        last.join(" | ")
    )
}

/// `arm`, `start` once armed, then [`RUN_BEFORE_SIGNAL`] periods running
/// with a current; the fault that stopped it on the way.
fn drive(ehsd: &Ehsd) -> Result<(), String> {
    if let Err(e) = ehsd.request(&Request::Arm) {
        panic!("arm from disabled refused: {e}\n{}", ehsd.proc.log_tail());
    }
    ehsd.wait_for("armed", WAIT, |s| state(s) == "armed")?;
    if let Err(refused) = ehsd.request(&Request::Start { trajectory: None }) {
        let status = ehsd.status();
        if latched(&status) {
            return Err(format!("{} before it ran", describe(&status)));
        }
        panic!("start refused: {refused}\n{}", ehsd.proc.log_tail());
    }
    let running = ehsd.wait_for("running", WAIT, |s| state(s) == "running")?;
    ehsd.wait_for("driving the valve", WAIT, |s| {
        state(s) == "running"
            && cycles(s) >= cycles(&running) + RUN_BEFORE_SIGNAL
            && current_ma(s) != 0.0
    })?;
    Ok(())
}
