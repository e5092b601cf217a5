//! How a run ends, as the process's exit status (docs/daemon.md, `systemd/ehsd.service`):
//! 0 only for a run that ended cleanly; a latched fault or e-stop, a refused start and a
//! lost telemetry sink each have their own code; anything else is 1.

use std::fmt;

/// The run ended disabled, nothing latched, every sink intact.
pub const CLEAN: u8 = 0;
/// An error that ended the daemon (the control thread stalled or failed, a backend that
/// could not be opened, ...): systemd restarts it, disabled.
pub const ERROR: u8 = 1;
/// The run ended with a latched fault or e-stop (the valve is off).
pub const FAULTED: u8 = 3;
/// A telemetry sink failed during the run (the run itself went on to its end).
pub const SINK_LOST: u8 = 4;
/// The daemon refused to start: an invalid configuration or gains, another instance
/// running, a directory it cannot write (EX_CONFIG). Restarting cannot help.
pub const REFUSED: u8 = 78;

/// A start refused for a reason that a restart cannot change; its message is the
/// reason's whole chain on one line.
#[derive(Debug)]
pub struct RefusedStart(pub String);

impl fmt::Display for RefusedStart {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RefusedStart {}

/// Marks an error as a refused start.
pub fn refused(e: anyhow::Error) -> anyhow::Error {
    anyhow::Error::new(RefusedStart(format!("{e:#}")))
}

/// The exit status of an error that ended the daemon.
pub fn of_error(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<RefusedStart>().is_some() {
        REFUSED
    } else {
        ERROR
    }
}
