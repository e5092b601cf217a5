//! Runs a child process and hands its output to the caller line by line,
//! with a deadline.

use std::io::{BufRead as _, BufReader, Read};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use anyhow::Context as _;

use crate::host::describe;

/// How a streamed run ended.
#[derive(Debug)]
pub enum End {
    Exited(ExitStatus),
    /// Killed at the deadline.
    TimedOut,
}

/// After `on_line` reports completion, how long the child gets to exit by itself.
const GRACE: Duration = Duration::from_secs(20);

/// Runs `command`, passing each line of its stdout and stderr to `on_line`,
/// which returns true once it has seen everything it needs. Kills the child
/// if it is still running at `timeout`, or [`GRACE`] after that.
pub fn run(
    command: &mut Command,
    timeout: Duration,
    mut on_line: impl FnMut(&str) -> bool,
) -> anyhow::Result<End> {
    let mut child = command
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot run `{}`", describe(command)))?;
    let (sender, lines) = mpsc::channel();
    let readers = [
        child.stdout.take().map(|out| forward(out, sender.clone())),
        child.stderr.take().map(|err| forward(err, sender)),
    ];
    let mut deadline = Instant::now() + timeout;
    let mut complete = false;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) => {
                if !complete && on_line(&line) {
                    complete = true;
                    deadline = deadline.min(Instant::now() + GRACE);
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => return kill(child),
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    for reader in readers.into_iter().flatten() {
        // A reader only ends at end of file; it cannot panic.
        let _ = reader.join();
    }
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(End::Exited(status));
        }
        if Instant::now() >= deadline {
            return kill(child);
        }
        thread::sleep(Duration::from_millis(10));
    }
}

fn kill(mut child: Child) -> anyhow::Result<End> {
    // Fails only if the child already exited, which is fine here.
    let _ = child.kill();
    child.wait()?;
    Ok(End::TimedOut)
}

/// Sends each line read from `pipe` (lossily decoded) until end of file.
fn forward(
    pipe: impl Read + Send + 'static,
    sender: mpsc::Sender<String>,
) -> thread::JoinHandle<()> {
    thread::spawn(move || {
        let mut reader = BufReader::new(pipe);
        let mut line = Vec::new();
        while reader
            .read_until(b'\n', &mut line)
            .is_ok_and(|read| read > 0)
        {
            let text = String::from_utf8_lossy(&line);
            if sender.send(text.trim_end_matches('\n').to_owned()).is_err() {
                return;
            }
            line.clear();
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_of_stdout_and_stderr_arrive() {
        let mut seen = Vec::new();
        let end = run(
            Command::new("sh").args(["-c", "echo one; echo two >&2; printf three"]),
            Duration::from_secs(10),
            |line| {
                seen.push(line.to_owned());
                false
            },
        )
        .expect("runs");
        assert!(matches!(end, End::Exited(status) if status.success()));
        seen.sort();
        assert_eq!(seen, ["one", "three", "two"]);
    }

    #[test]
    fn a_hanging_child_is_killed_at_the_deadline() {
        let start = Instant::now();
        let end = run(
            Command::new("sh").args(["-c", "echo started; exec sleep 30"]),
            Duration::from_millis(300),
            |_| false,
        )
        .expect("runs");
        assert!(matches!(end, End::TimedOut));
        assert!(start.elapsed() < Duration::from_secs(10));
    }

    #[test]
    fn exit_status_is_reported() {
        let end = run(
            Command::new("sh").args(["-c", "exit 7"]),
            Duration::from_secs(10),
            |_| false,
        )
        .expect("runs");
        assert!(matches!(end, End::Exited(status) if status.code() == Some(7)));
    }
}
