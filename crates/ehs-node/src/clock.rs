//! CLOCK_MONOTONIC time, and stopping on SIGINT/SIGTERM. The loops themselves run on
//! `ehs_rt::PeriodicTimer` (absolute deadlines; a late wake-up skips the deadlines it
//! missed instead of bursting to catch up).

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nix::errno::Errno;
use nix::sys::signal::{SigSet, Signal};
use nix::time::{ClockId, clock_gettime};

/// CLOCK_MONOTONIC now, as time since boot. Shared by every process on the
/// machine, so a trace written by one can be lined up with another's.
pub fn monotonic_now() -> Result<Duration, Errno> {
    clock_gettime(ClockId::CLOCK_MONOTONIC).map(Duration::from)
}

/// Blocks SIGINT and SIGTERM in this thread (and so in every thread it
/// spawns afterwards: call it first) and returns a flag that a dedicated
/// thread sets when one arrives. The real-time loop only reads the flag.
pub fn stop_on_signals() -> io::Result<Arc<AtomicBool>> {
    let mut signals = SigSet::empty();
    signals.add(Signal::SIGINT);
    signals.add(Signal::SIGTERM);
    signals.thread_block().map_err(io::Error::from)?;
    let flag = Arc::new(AtomicBool::new(false));
    let raised = Arc::clone(&flag);
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            if signals.wait().is_ok() {
                raised.store(true, Ordering::Release);
            }
        })?;
    Ok(flag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_time_never_goes_back() {
        let a = monotonic_now().expect("clock");
        let b = monotonic_now().expect("clock");
        assert!(b >= a);
    }
}
