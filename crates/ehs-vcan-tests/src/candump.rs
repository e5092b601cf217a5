//! The `candump -L` log format, which ehs-node's `--record` writes too:
//! `(1700000000.123456) vcan0 101#0102030405060708`, and a candump process
//! recording one interface.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::str::FromStr;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use ehs_can::{Frame, IfName};
use nix::sys::signal::Signal;

use crate::{Proc, all_frame_receivers, tool};

/// One line of a `candump -L` log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoggedFrame {
    /// The timestamp: wall-clock time, microseconds since the epoch.
    pub wall_us: u64,
    /// The interface it was seen on.
    pub iface: IfName,
    /// The frame.
    pub frame: Frame,
}

impl LoggedFrame {
    /// The timestamp in seconds since the epoch.
    pub fn seconds(&self) -> f64 {
        self.wall_us as f64 / 1e6
    }
}

impl FromStr for LoggedFrame {
    type Err = anyhow::Error;

    fn from_str(line: &str) -> anyhow::Result<Self> {
        let [stamp, iface, frame] = line.split_whitespace().collect::<Vec<_>>()[..] else {
            bail!("not a candump -L line (3 fields): {line:?}");
        };
        let stamp = stamp
            .strip_prefix('(')
            .and_then(|s| s.strip_suffix(')'))
            .with_context(|| format!("no (timestamp) in {line:?}"))?;
        let wall_us = match stamp.split_once('.') {
            Some((s, us)) if us.len() == 6 => s.parse::<u64>().ok().zip(us.parse::<u64>().ok()),
            _ => None,
        }
        .map(|(s, us)| s * 1_000_000 + us)
        .with_context(|| format!("timestamp is not SECONDS.MICROSECONDS in {line:?}"))?;
        Ok(Self {
            wall_us,
            iface: IfName::new(iface).with_context(|| format!("interface name in {line:?}"))?,
            frame: frame
                .parse()
                .with_context(|| format!("frame in {line:?}"))?,
        })
    }
}

/// Every line of the log at `path`.
pub fn read_log(path: &Path) -> anyhow::Result<Vec<LoggedFrame>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    text.lines()
        .map(str::parse)
        .collect::<anyhow::Result<_>>()
        .with_context(|| format!("in {}", path.display()))
}

/// `candump -L` recording one interface into a file (the tool the runner
/// passes in `EHS_CANDUMP`).
#[derive(Debug)]
pub struct Candump {
    proc: Proc,
    path: PathBuf,
}

impl Candump {
    /// Starts `candump -L ARGS IFACE` writing to `path` (its stderr next to
    /// it, `.stderr` appended), and waits until it receives every frame.
    pub fn start(iface: &str, args: &[&str], path: PathBuf) -> anyhow::Result<Self> {
        let before = all_frame_receivers(iface)?;
        let out =
            File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut command = Command::new(tool("EHS_CANDUMP", "candump"));
        command.arg("-L").args(args).arg(iface);
        let mut stderr = path.clone().into_os_string();
        stderr.push(".stderr");
        let mut proc = Proc::spawn_with_stdout("candump", &mut command, out, stderr.into())?;
        let deadline = Instant::now() + Duration::from_secs(10);
        while all_frame_receivers(iface)? <= before {
            if let Some(status) = proc.exited()? {
                bail!("candump exited early ({status}):\n{}", proc.log_tail());
            }
            if Instant::now() > deadline {
                bail!("candump did not start listening within 10 s");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(Self { proc, path })
    }

    /// Stops candump with SIGINT and returns what it logged.
    pub fn stop(mut self) -> anyhow::Result<Vec<LoggedFrame>> {
        self.proc.signal(Signal::SIGINT)?;
        self.proc.wait(Duration::from_secs(10))?;
        read_log(&self.path)
    }

    /// Waits for candump to exit by itself (e.g. with `-n COUNT`), then
    /// returns what it logged; an error if it failed.
    pub fn finish(mut self, timeout: Duration) -> anyhow::Result<Vec<LoggedFrame>> {
        let status = self.proc.wait(timeout)?;
        if !status.success() {
            bail!("candump failed ({status}):\n{}", self.proc.log_tail());
        }
        read_log(&self.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_candump_log_lines() {
        let line: LoggedFrame = "(1797445958.001804) vcan0 101#8900D1063514DB12"
            .parse()
            .unwrap();
        assert_eq!(line.wall_us, 1_797_445_958_001_804);
        assert_eq!(line.seconds(), 1_797_445_958.001_804);
        assert_eq!(line.iface.as_str(), "vcan0");
        assert_eq!(line.frame.to_string(), "101#8900D1063514DB12");
        for bad in [
            "",
            "(1797445958.001804) vcan0",
            "1797445958.001804 vcan0 101#00",
            "(1797445958.0018) vcan0 101#00",
            "(1797445958.001804) vcan0 101#0",
            "(1797445958.001804) vcan0 101#00 extra",
        ] {
            assert!(bad.parse::<LoggedFrame>().is_err(), "{bad:?}");
        }
    }
}
