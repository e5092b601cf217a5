//! The `ehsctl` socket's handler: e-stops go straight to the control thread's e-stop
//! flag; every other request is forwarded to the supervisor loop, which answers it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, bounded, unbounded};
use ehs_socket::{Handler, Request, Response, TelemetryLine};

/// A request waiting for the supervisor, with the channel for its answer.
pub type Pending = (Request, Sender<Response>);

/// How long a socket request waits for the supervisor.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(3);

/// The handler the socket server calls.
pub struct SocketHandler {
    estop: Arc<AtomicBool>,
    requests: Sender<Pending>,
    telemetry: Arc<Mutex<Snapshot>>,
}

/// Every joint's name and newest telemetry line (none before its first record), in
/// configuration order.
pub type Snapshot = Vec<(String, Option<TelemetryLine>)>;

impl SocketHandler {
    /// A handler and the supervisor's end of its request channel.
    pub fn new(
        estop: Arc<AtomicBool>,
        telemetry: Arc<Mutex<Snapshot>>,
    ) -> (Self, Receiver<Pending>) {
        let (requests, rx) = unbounded();
        (
            Self {
                estop,
                requests,
                telemetry,
            },
            rx,
        )
    }
}

impl Handler for SocketHandler {
    fn handle(&self, req: Request) -> Response {
        if req == Request::Estop {
            // Seen by the control thread at its next check, at most half a period away.
            self.estop.store(true, Ordering::Release);
            return Response::message("e-stop requested: valve de-energised");
        }
        let (tx, rx) = bounded(1);
        if self.requests.send((req, tx)).is_err() {
            return Response::error("ehsd is shutting down");
        }
        rx.recv_timeout(ANSWER_TIMEOUT)
            .unwrap_or_else(|_| Response::error("ehsd did not answer in time"))
    }

    fn telemetry(&self, joint: Option<&str>) -> Result<Option<TelemetryLine>, String> {
        let Ok(lines) = self.telemetry.lock() else {
            return Ok(None);
        };
        let names = || {
            let names: Vec<&str> = lines.iter().map(|(n, _)| n.as_str()).collect();
            names.join(", ")
        };
        match (joint, lines.as_slice()) {
            (None, [] | [_]) => Ok(lines.first().and_then(|(_, l)| l.clone())),
            (None, _) => Err(format!(
                "ehsd drives several joints ({}): give --joint NAME",
                names()
            )),
            (Some(name), _) => lines
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, l)| l.clone())
                .ok_or_else(|| format!("no joint '{name}' (joints: {})", names())),
        }
    }
}
