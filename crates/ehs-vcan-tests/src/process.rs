//! A child process of a test: its output in a log file, killed and reaped
//! on drop, so that no path (a panic included) leaves it running.

use std::fs::File;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// A running (or exited, not yet dropped) child process.
#[derive(Debug)]
pub struct Proc {
    name: String,
    child: Child,
    log: PathBuf,
    status: Option<ExitStatus>,
}

impl Proc {
    /// Starts `command` (stdin null) with its stdout and stderr in `log`.
    pub fn spawn(
        name: impl Into<String>,
        command: &mut Command,
        log: PathBuf,
    ) -> anyhow::Result<Self> {
        let out = File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
        let err = out.try_clone().context("cannot share the log file")?;
        Self::start(name.into(), command.stdout(out).stderr(err), log)
    }

    /// Starts `command` (stdin null) with its stdout in `stdout` and its
    /// stderr in `log`.
    pub fn spawn_with_stdout(
        name: impl Into<String>,
        command: &mut Command,
        stdout: File,
        log: PathBuf,
    ) -> anyhow::Result<Self> {
        let err = File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
        Self::start(name.into(), command.stdout(stdout).stderr(err), log)
    }

    fn start(name: String, command: &mut Command, log: PathBuf) -> anyhow::Result<Self> {
        let child = command
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("cannot run {name} ({command:?})"))?;
        Ok(Self {
            name,
            child,
            log,
            status: None,
        })
    }

    /// The name given at the start, for messages.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The process ID.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends `signal`; an error if the child was reaped already (its PID may
    /// then be another process's).
    pub fn signal(&self, signal: Signal) -> anyhow::Result<()> {
        if self.status.is_some() {
            bail!("{} already exited", self.name);
        }
        let pid = Pid::from_raw(i32::try_from(self.child.id()).context("PID out of range")?);
        kill(pid, signal).with_context(|| format!("cannot send {signal} to {}", self.name))
    }

    /// The exit status if the child has exited (and is now reaped).
    pub fn exited(&mut self) -> anyhow::Result<Option<ExitStatus>> {
        if self.status.is_none() {
            self.status = self
                .child
                .try_wait()
                .with_context(|| format!("cannot wait for {}", self.name))?;
        }
        Ok(self.status)
    }

    /// Waits for the child to exit; after `timeout` kills it and fails with
    /// the end of its log.
    pub fn wait(&mut self, timeout: Duration) -> anyhow::Result<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.exited()? {
                return Ok(status);
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                self.status = self.child.wait().ok();
                bail!(
                    "{} did not exit within {timeout:?}:\n{}",
                    self.name,
                    self.log_tail()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The share of one CPU the process used since it started (user and
    /// system time over its age), from /proc; NaN if unreadable.
    pub fn cpu_share(&self) -> f64 {
        let stat =
            std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).unwrap_or_default();
        // The fields after the command name (which is in parentheses).
        let fields: Vec<&str> = stat
            .rsplit_once(')')
            .map_or("", |(_, rest)| rest)
            .split_whitespace()
            .collect();
        let field = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok());
        let uptime: Option<f64> = std::fs::read_to_string("/proc/uptime")
            .ok()
            .and_then(|u| u.split_whitespace().next()?.parse().ok());
        // Clock ticks per second: 100 on Linux (USER_HZ).
        let hz = 100.0;
        match (field(11), field(12), field(19), uptime) {
            (Some(utime), Some(stime), Some(start), Some(uptime)) => {
                (utime + stime) / hz / (uptime - start / hz).max(1e-3)
            }
            _ => f64::NAN,
        }
    }

    /// The log's last 30 lines under a header naming the process, for messages.
    pub fn log_tail(&self) -> String {
        format!(
            "---- {} ({}) ----\n{}",
            self.name,
            self.log.display(),
            last_lines(&self.log, 30)
        )
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if !matches!(self.exited(), Ok(Some(_))) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The last `n` lines of the file at `path` (empty if unreadable).
fn last_lines(path: &Path, n: usize) -> String {
    let mut text = String::new();
    if let Ok(mut file) = File::open(path) {
        let _ = file.read_to_string(&mut text);
    }
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}
