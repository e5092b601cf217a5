//! ehsd under test: the daemon process on the socketcan backend, driven
//! and watched through its control socket (ehs-socket's client, in this
//! process: under the VM's emulation an `ehsctl` process start takes
//! 80-400 ms of CPU, which the node's loop on the same CPU needs).

use std::cell::RefCell;
use std::path::PathBuf;
use std::process::{Command, ExitStatus};
use std::time::{Duration, Instant};

use ehs_socket::{Client, Request, Response};
use ehs_vcan_tests::cpus::{LOOP_CPU, on_cpu};
use ehs_vcan_tests::{Proc, tool};
use nix::sys::signal::Signal;
use serde_json::Value;

use crate::setup::{Setup, utf8};

/// How long a resumed or restarted ehsd is watched: control periods by its
/// own count (0.3 s at 1 kHz).
pub(crate) const WATCH_CYCLES: u64 = 300;
/// The longest wait for a daemon that runs to get somewhere.
const WAIT: Duration = Duration::from_secs(20);

/// ehsd on the socketcan backend, driven through its socket.
pub(crate) struct Ehsd {
    pub(crate) proc: Proc,
    socket: PathBuf,
    /// How long each request took, ms.
    request_ms: RefCell<Vec<f64>>,
}

impl Ehsd {
    /// Starts ehsd and waits until it answers on its socket.
    pub(crate) fn spawn(setup: &Setup, tag: &str) -> Self {
        let mut command = Command::new(tool("EHSD_BIN", "ehsd"));
        command.args(["--config", utf8(&setup.config)]);
        // All of ehsd's threads start on its CPU (see `setup.rs`).
        let proc = on_cpu(LOOP_CPU, || {
            Proc::spawn(
                format!("ehsd {tag}"),
                &mut command,
                setup.path(&format!("{tag}-ehsd.log")),
            )
        })
        .expect("ehsd starts");
        let mut ehsd = Self {
            proc,
            socket: setup.socket.clone(),
            request_ms: RefCell::new(Vec::new()),
        };
        let deadline = Instant::now() + WAIT;
        loop {
            if let Some(status) = ehsd.proc.exited().expect("wait for ehsd") {
                panic!(
                    "ehsd exited at start-up ({status}):\n{}",
                    ehsd.proc.log_tail()
                );
            }
            if ehsd.request(&Request::Status).is_ok() {
                return ehsd;
            }
            assert!(
                Instant::now() < deadline,
                "ehsd did not answer on {} within {WAIT:?}:\n{}",
                ehsd.socket.display(),
                ehsd.proc.log_tail()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// One request on a new connection: the daemon's JSON answer, or why
    /// it failed (an error response's line, or the client's error).
    pub(crate) fn request(&self, request: &Request) -> Result<Value, String> {
        let started = Instant::now();
        let answer = Client::connect(&self.socket).and_then(|mut c| c.request(request));
        self.request_ms
            .borrow_mut()
            .push(started.elapsed().as_secs_f64() * 1e3);
        let what = serde_json::to_string(request).unwrap_or_default();
        match answer {
            Ok((Response::Error(_), line)) => Err(format!("{what} refused: {line}")),
            Ok((_, line)) => serde_json::from_str(&line)
                .map_err(|e| format!("{what}: the answer is no JSON ({e}): {line}")),
            Err(e) => Err(format!("{what} failed: {e}")),
        }
    }

    pub(crate) fn status(&self) -> Value {
        self.request(&Request::Status)
            .unwrap_or_else(|e| panic!("{e}\n{}", self.proc.log_tail()))
    }

    /// Polls `status` until `done`; an error if ehsd latches a fault
    /// first (in the VM: a stall) or after `timeout`.
    pub(crate) fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        done: impl Fn(&Value) -> bool,
    ) -> Result<Value, String> {
        let deadline = Instant::now() + timeout;
        loop {
            let status = self.status();
            if done(&status) {
                return Ok(status);
            }
            if latched(&status) {
                return Err(format!("{} while waiting for {what}", describe(&status)));
            }
            if Instant::now() > deadline {
                return Err(format!(
                    "not {what} within {timeout:?}: {}",
                    describe(&status)
                ));
            }
            // Not faster: the VM's emulation makes every request slow.
            std::thread::sleep(Duration::from_millis(25));
        }
    }

    /// Polls `status` until the control loop has run `periods` more than at
    /// `from`, by its own count and in whatever state; panics after [`WAIT`].
    pub(crate) fn run_cycles(&self, from: &Value, periods: u64) -> Value {
        let target = cycles(from) + periods;
        let deadline = Instant::now() + WAIT;
        loop {
            let status = self.status();
            if cycles(&status) >= target {
                return status;
            }
            assert!(
                Instant::now() < deadline,
                "ehsd's loop did not run {periods} periods within {WAIT:?}: {} cycles, {}\n{}",
                cycles(&status),
                describe(&status),
                self.proc.log_tail()
            );
            std::thread::sleep(Duration::from_millis(25));
        }
    }

    /// `N, median M ms, max X ms` of the requests so far.
    pub(crate) fn request_times(&self) -> String {
        let mut ms = self.request_ms.borrow().clone();
        ms.sort_by(f64::total_cmp);
        match ms.last() {
            Some(max) => format!(
                "{} calls, median {:.1} ms, max {max:.1} ms",
                ms.len(),
                ms[ms.len() / 2]
            ),
            None => "no calls".into(),
        }
    }

    /// SIGTERM, then the exit status.
    pub(crate) fn terminate(mut self) -> (ExitStatus, String) {
        self.proc.signal(Signal::SIGTERM).expect("signal ehsd");
        let status = self.proc.wait(WAIT).expect("ehsd exits");
        (status, self.proc.log_tail())
    }
}

pub(crate) fn state(status: &Value) -> &str {
    status["state"].as_str().unwrap_or("?")
}

pub(crate) fn latched(status: &Value) -> bool {
    matches!(state(status), "faulted" | "e-stopped")
}

/// The control periods ehsd has run since it started.
pub(crate) fn cycles(status: &Value) -> u64 {
    status["cycles"].as_u64().unwrap_or(0)
}

pub(crate) fn current_ma(status: &Value) -> f64 {
    status["current_ma"].as_f64().unwrap_or(f64::NAN)
}

/// `faulted (E104 JointFault), 0.000 mA, max wake-up latency 812 us`.
pub(crate) fn describe(status: &Value) -> String {
    let fault = match &status["fault"] {
        Value::Null => String::new(),
        f => format!(" (E{} {})", f["code"], f["kind"].as_str().unwrap_or("?")),
    };
    format!(
        "{}{fault}, {:.3} mA, max wake-up latency {:.0} us",
        state(status),
        current_ma(status),
        status["wakeup_latency_us"]["max"]
            .as_f64()
            .unwrap_or(f64::NAN)
    )
}
