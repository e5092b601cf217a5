//! SIGTERM, SIGINT and SIGHUP as events on a channel, for the supervisor's `select!`.

use std::thread::JoinHandle;

use anyhow::{Context, Result};
use crossbeam_channel::{Receiver, unbounded};
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::{Handle, Signals};

/// What a signal asks of the daemon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SignalEvent {
    /// SIGTERM or SIGINT: controlled stop, then exit.
    Stop,
    /// SIGHUP: reload the configuration.
    Reload,
}

/// The signals thread and the channel it feeds.
pub struct SignalEvents {
    /// One event per signal received.
    pub events: Receiver<SignalEvent>,
    handle: Handle,
    thread: Option<JoinHandle<()>>,
}

/// Installs the handlers and starts the thread that forwards them.
pub fn listen() -> Result<SignalEvents> {
    let mut signals =
        Signals::new([SIGTERM, SIGINT, SIGHUP]).context("cannot install signal handlers")?;
    let handle = signals.handle();
    let (tx, events) = unbounded();
    let thread = std::thread::Builder::new()
        .name("ehsd-signals".into())
        .spawn(move || {
            for signal in signals.forever() {
                let event = if signal == SIGHUP {
                    SignalEvent::Reload
                } else {
                    SignalEvent::Stop
                };
                if tx.send(event).is_err() {
                    break;
                }
            }
        })
        .context("cannot start the signal thread")?;
    Ok(SignalEvents {
        events,
        handle,
        thread: Some(thread),
    })
}

impl Drop for SignalEvents {
    fn drop(&mut self) {
        self.handle.close();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}
