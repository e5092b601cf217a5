//! Getting one ehsd to drive the valve: the warm-up run, arming and
//! starting through its socket, resetting after a VM stall, and the black box
//! of a spoiled try.

use std::time::{Duration, Instant};

use ehs_socket::Request;
use serde::Deserialize;

use crate::ehsd::{Ehsd, describe, latched, state};
use crate::node::Plant;
use crate::setup::Setup;

/// The columns of ehsd's black box CSV (its rows are written by
/// `crates/ehsd/src/supervisor/sinks/row.rs`) shown for a spoiled try.
#[derive(Deserialize)]
struct BlackBoxRow {
    state: String,
    fault_code: String,
    current_a: f64,
    sensor_age_s: f64,
    latency_s: f64,
    exec_s: f64,
}

/// Tries at driving one ehsd to running within an attempt.
const ENERGISE_TRIES: usize = 8;
/// How long the warm-up run lasts (after [`RUN_BEFORE_SIGNAL`]).
const WARM_UP: Duration = Duration::from_millis(200);
/// How long ehsd runs before it is signalled.
const RUN_BEFORE_SIGNAL: Duration = Duration::from_millis(20);

/// Starts ehs-node and ehsd, and drives ehsd through its socket to running.
/// When ehsd faults on the way (in the VM: a stall of the node, or of ehsd,
/// which also trips the node's deadman), it is reset and tried again; the
/// attempt is spoiled (an error) after [`ENERGISE_TRIES`]. Only what follows
/// the signal is evaluated, so these earlier trips and fault resets do not
/// matter; that the node was energised by ehsd at the signal is checked on
/// its trace ([`deadman_trip`](crate::trips::deadman_trip)).
pub(crate) fn energise(setup: &Setup, tag: &str) -> Result<(Plant, Ehsd), String> {
    let plant = Plant::spawn(setup, tag);
    let ehsd = Ehsd::spawn(setup, tag);
    let fresh = ehsd.status();
    assert_eq!(state(&fresh), "disabled", "a freshly started ehsd: {fresh}");
    // A warm-up run first: under the VM's emulation the first control
    // cycles of a new ehsd process run code the emulator has yet to
    // translate for it, and take long enough (1-2 ms) to trip the node's
    // deadman. Whatever it does to the node is not evaluated.
    let mut faults = Vec::new();
    for _ in 0..ENERGISE_TRIES {
        let warm = drive(&ehsd);
        if warm.is_ok() {
            std::thread::sleep(WARM_UP);
        }
        back_to_disabled(&ehsd);
        match warm {
            Ok(()) => break,
            Err(fault) => faults.push(format!("warm-up: {fault}")),
        }
    }
    for _ in 0..ENERGISE_TRIES {
        match drive(&ehsd) {
            Ok(()) => return Ok((plant, ehsd)),
            Err(fault) => faults.push(format!("{fault} [{}]", black_box(setup))),
        }
        back_to_disabled(&ehsd);
    }
    let ctl = ehsd.request_times();
    drop(ehsd);
    Err(format!(
        "{}; requests: {ctl}; {}",
        faults.join("; "),
        plant.diagnose(&setup.cfg)
    ))
}

/// Brings `ehsd` back to disabled: `reset` from a latched fault, `stop`
/// from the other states (the state may change meanwhile,
/// e.g. a fault during the stop's ramp: then the next request follows it).
fn back_to_disabled(ehsd: &Ehsd) {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut refused = None;
    loop {
        let status = ehsd.status();
        let request = match state(&status) {
            "disabled" => return,
            "stopping" => None,
            _ if latched(&status) => Some(Request::Reset),
            _ => Some(Request::Stop),
        };
        if let Some(request) = request {
            refused = ehsd.request(&request).err();
        }
        assert!(
            Instant::now() < deadline,
            "ehsd not back to disabled within 10 s: {} (last refusal: {refused:?})\n{}",
            describe(&ehsd.status()),
            ehsd.proc.log_tail()
        );
        std::thread::sleep(Duration::from_millis(25));
    }
}

/// What ehsd's newest black box (written on every fault) shows of the
/// periods before the fault: `state/fault, current mA, sensor age ms,
/// wake-up latency ms, exec ms` for the last few, for a spoiled try.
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

/// `arm`, then `start` until ehsd has armed and accepts it (so that it is
/// armed, and exposed to a stall, for one request at most), then [`RUN_BEFORE_SIGNAL`]; the fault that stopped it on the way.
fn drive(ehsd: &Ehsd) -> Result<(), String> {
    if let Err(e) = ehsd.request(&Request::Arm) {
        panic!("arm from disabled refused: {e}\n{}", ehsd.proc.log_tail());
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let refused = match ehsd.request(&Request::Start { trajectory: None }) {
            Ok(_) => break,
            Err(e) => e,
        };
        if !refused.contains("refused while arming") {
            let status = ehsd.status();
            match state(&status) {
                "arming" => {}
                _ if latched(&status) => {
                    return Err(format!("{} before it ran", describe(&status)));
                }
                _ => panic!("start refused: {refused}\n{}", ehsd.proc.log_tail()),
            }
        }
        if Instant::now() > deadline {
            return Err(format!(
                "not armed within 10 s: {}",
                describe(&ehsd.status())
            ));
        }
        // Arming takes a few periods; no storm of requests meanwhile.
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(RUN_BEFORE_SIGNAL);
    Ok(())
}
