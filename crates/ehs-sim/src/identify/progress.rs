//! Progress of `identify` on stderr: a line per phase saying what it does, and for the
//! dead-time scans how far they are. On a terminal a scan's percentage is updated in
//! place; piped, every quarter is a plain line (no ANSI codes).

use std::io::IsTerminal;

/// Where progress goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// Nowhere (the library's tests).
    Silent,
    /// Stderr, with in-place updates only if `tty`.
    Stderr {
        /// Stderr is a terminal.
        tty: bool,
    },
}

impl Progress {
    /// Stderr, whether or not it is a terminal.
    pub fn stderr() -> Self {
        Self::Stderr {
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// Starts a phase: one line saying what it does.
    pub fn phase(&self, what: &str) {
        if let Self::Stderr { .. } = self {
            eprintln!("ehs-sim identify: {what}");
        }
    }

    /// `done` of `total` steps of the current phase, under the name `what`.
    pub fn step(&self, what: &str, done: usize, total: usize) {
        let Self::Stderr { tty } = *self else {
            return;
        };
        if total == 0 || done == 0 || done > total {
            return;
        }
        let percent = 100 * done / total;
        if tty {
            let end = if done == total { "\n" } else { "" };
            eprint!("\r\x1b[2Kehs-sim identify:   {what}: {done}/{total} ({percent} %){end}");
        } else if done * 4 / total != (done - 1) * 4 / total {
            eprintln!("ehs-sim identify:   {what}: {done}/{total} ({percent} %)");
        }
    }
}
