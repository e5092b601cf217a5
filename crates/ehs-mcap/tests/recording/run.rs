//! A recorded run for the tests: 1 kHz telemetry, state-change events, the configuration
//! at the start and at a reload, the latency at the end; and a file that can be read while
//! it is written.

use std::io::{self, Cursor, Seek, SeekFrom, Write};
use std::sync::{Arc, Mutex, PoisonError};

use ehs_mcap::{Recorder, RunChannels, config_record, log_time_ns, run_metadata};
use ehs_telemetry::{Event, EventKind, LatencyStats, Percentiles, StateCode, Telemetry, finite};

/// The control period, s.
pub const PERIOD_S: f64 = 0.001;
/// The configuration as read at the start.
pub const CONFIG: &[u8] = b"[controller]\nperiod_s = 0.001\n";
/// The configuration after the reload.
pub const RELOADED: &[u8] = b"[controller]\nperiod_s = 0.001\n[controller.smc]\nK = 2.0\n";
/// The cycle of the reload.
pub const RELOAD_CYCLE: u64 = 2_500;

/// The state changes: (cycle, state code, name).
pub const STATES: &[(u64, u8, &str)] = &[
    (100, 1, "arming"),
    (200, 2, "armed"),
    (300, 3, "running"),
    (4_500, 5, "stopping"),
    (4_700, 0, "disabled"),
];

/// A file in memory that the test can copy while the recorder writes it: what a reader
/// finds on disk if the process is killed at that moment.
#[derive(Clone, Default)]
pub struct SharedFile(Arc<Mutex<Cursor<Vec<u8>>>>);

impl SharedFile {
    /// The bytes written so far.
    pub fn snapshot(&self) -> Vec<u8> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get_ref()
            .clone()
    }
}

impl Write for SharedFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Seek for SharedFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .seek(pos)
    }
}

/// The state code at `cycle`.
pub fn state_at(cycle: u64) -> u8 {
    STATES
        .iter()
        .rev()
        .find(|(c, _, _)| *c <= cycle)
        .map_or(0, |s| s.1)
}

/// The telemetry of `cycle`: a 0.5 Hz sine reference and a lagging angle.
pub fn telemetry(cycle: u64) -> Telemetry {
    let t_s = cycle as f64 * PERIOD_S;
    let reference = 0.3 * (std::f64::consts::PI * t_s).sin();
    let angle = 0.3 * (std::f64::consts::PI * (t_s - 0.1)).sin();
    Telemetry {
        cycle,
        t_s,
        state_code: Some(state_at(cycle)),
        fault_code: Some(0),
        ref_rad: Some(reference),
        theta_meas_rad: Some(angle),
        theta_true_rad: Some(reference - 1e-4),
        error_rad: Some(-1e-4),
        current_a: Some(0.004 * (reference - angle)),
        pl_pa: Some(1.0e6 * reference),
        dead_time_est_s: finite(if cycle > 300 { 0.1 } else { f64::NAN }),
        latency_s: Some(12e-6),
        ..Telemetry::default()
    }
}

/// What [`record`] wrote.
#[derive(Debug, Default)]
pub struct Written {
    /// Telemetry messages.
    pub telemetry: u64,
    /// Events.
    pub events: u64,
}

/// Records `cycles` periods on `recorder` (channels under `prefix`), calling `each` after
/// every period; the latency message and `finish` are the caller's.
pub fn record<W: Write + Seek>(
    recorder: &mut Recorder<W>,
    prefix: &str,
    cycles: u64,
    mut each: impl FnMut(u64, &Written),
) -> (RunChannels, Written) {
    recorder
        .metadata(
            "run",
            run_metadata("ehsd", "0.1.0", [("backend".into(), "sim".into())]),
        )
        .unwrap();
    config_record(recorder, "config/sim.toml", CONFIG, 0, "start").unwrap();
    let channels = RunChannels::add(recorder, prefix).unwrap();
    let mut written = Written::default();
    for cycle in 0..cycles {
        let t = telemetry(cycle);
        let log_time = log_time_ns(t.t_s);
        recorder.write(&channels.telemetry, log_time, &t).unwrap();
        written.telemetry += 1;
        if let Some((_, code, name)) = STATES.iter().find(|s| s.0 == cycle) {
            let event = Event {
                t_s: t.t_s,
                kind: EventKind::State,
                state: StateCode::from_code(*code),
                fault_code: 0,
                text: format!("state {name}"),
            };
            recorder.write(&channels.events, log_time, &event).unwrap();
            written.events += 1;
        }
        if cycle == RELOAD_CYCLE {
            config_record(recorder, "config/sim.toml", RELOADED, log_time, "reload").unwrap();
        }
        each(cycle, &written);
    }
    (channels, written)
}

/// The latency message at the end of a run of `cycles`.
pub fn latency(cycles: u64) -> LatencyStats {
    LatencyStats {
        cycles,
        wakeup_latency_us: Percentiles {
            p50: 13.9,
            p99: 24.6,
            p999: 40.0,
            max: 342.0,
        },
        exec_time_us: Percentiles {
            p50: 3.1,
            p99: 6.7,
            p999: 9.0,
            max: 30.0,
        },
        ..LatencyStats::default()
    }
}
