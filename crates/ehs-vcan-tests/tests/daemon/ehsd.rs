//! ehsd under test: the daemon process on the socketcan backend, driven
//! and watched through `ehsctl --json`.

use std::cell::RefCell;
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use ehs_vcan_tests::{Proc, tool};
use nix::sys::signal::Signal;
use serde_json::Value;

use crate::setup::{Setup, utf8};

/// How long a resumed or restarted ehsd is watched.
pub(crate) const WATCH: Duration = Duration::from_millis(300);

/// ehsd on the socketcan backend, driven by `ehsctl`.
pub(crate) struct Ehsd {
    pub(crate) proc: Proc,
    socket: PathBuf,
    /// How long each `ehsctl` call took, ms.
    ctl_ms: RefCell<Vec<f64>>,
}

impl Ehsd {
    /// Starts ehsd and waits until it answers on its socket.
    pub(crate) fn spawn(setup: &Setup, tag: &str) -> Self {
        let mut command = Command::new(tool("EHSD_BIN", "ehsd"));
        command.args(["--config", utf8(&setup.config)]);
        let proc = Proc::spawn(
            format!("ehsd {tag}"),
            &mut command,
            setup.path(&format!("{tag}-ehsd.log")),
        )
        .expect("ehsd starts");
        let mut ehsd = Self {
            proc,
            socket: setup.socket.clone(),
            ctl_ms: RefCell::new(Vec::new()),
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(status) = ehsd.proc.exited().expect("wait for ehsd") {
                panic!(
                    "ehsd exited at start-up ({status}):\n{}",
                    ehsd.proc.log_tail()
                );
            }
            if ehsd.ctl(&["status"]).is_ok() {
                return ehsd;
            }
            assert!(
                Instant::now() < deadline,
                "ehsd did not answer on {} within 20 s:\n{}",
                ehsd.socket.display(),
                ehsd.proc.log_tail()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// `ehsctl --socket SOCKET --json ARGS`: the daemon's JSON answer, or
    /// why the command failed.
    pub(crate) fn ctl(&self, args: &[&str]) -> Result<Value, String> {
        let ehsctl = tool("EHSCTL_BIN", "ehsctl");
        let started = Instant::now();
        let out = Command::new(&ehsctl)
            .arg("--socket")
            .arg(&self.socket)
            .arg("--json")
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", ehsctl.display()));
        self.ctl_ms
            .borrow_mut()
            .push(started.elapsed().as_secs_f64() * 1e3);
        let stdout = String::from_utf8_lossy(&out.stdout);
        let command = format!("ehsctl {}", args.join(" "));
        if !out.status.success() {
            return Err(format!(
                "`{command}` failed ({}): {} {}",
                out.status,
                stdout.trim(),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        serde_json::from_str(stdout.trim())
            .map_err(|e| format!("`{command}` printed no JSON ({e}): {stdout}"))
    }

    pub(crate) fn status(&self) -> Value {
        self.ctl(&["status"])
            .unwrap_or_else(|e| panic!("{e}\n{}", self.proc.log_tail()))
    }

    /// Polls `ehsctl status` until `done`; an error if ehsd latches a fault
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
            // Not faster: every ehsctl is a process start, which is slow
            // under the VM's emulation and competes with the loops.
            std::thread::sleep(Duration::from_millis(25));
        }
    }

    /// `N, median M ms, max X ms` of the `ehsctl` calls so far.
    pub(crate) fn ctl_times(&self) -> String {
        let mut ms = self.ctl_ms.borrow().clone();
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
        let status = self.proc.wait(Duration::from_secs(20)).expect("ehsd exits");
        (status, self.proc.log_tail())
    }
}

pub(crate) fn state(status: &Value) -> &str {
    status["state"].as_str().unwrap_or("?")
}

pub(crate) fn latched(status: &Value) -> bool {
    matches!(state(status), "faulted" | "e-stopped")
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
