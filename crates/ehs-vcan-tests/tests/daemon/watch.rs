//! The node's frames as they go out, seen from this process: a second
//! controller-side receiver on vcan0. A test waits on them for the node's own
//! evidence (a sensor frame every sensor period of the node's clock) rather
//! than for an amount of wall time.

use std::time::{Duration, Instant};

use ehs_can::{CanBus as _, SocketCanBus};
use ehs_link::controller_receive_ids;
use ehs_protocol::{Message, ProtocolConfig, decode};
use ehs_vcan_tests::VCAN0;

/// A receiver of the frames the node sends, from its opening on.
pub(crate) struct Watch {
    bus: SocketCanBus,
    cfg: ProtocolConfig,
}

impl Watch {
    pub(crate) fn open(cfg: &ProtocolConfig) -> Self {
        let bus = SocketCanBus::open(VCAN0, &controller_receive_ids(cfg))
            .unwrap_or_else(|e| panic!("{e}"));
        Self { bus, cfg: *cfg }
    }

    /// Waits until the node has sent `n` sensor frames flagged
    /// `DeadmanLatched` since the opening: it has then run latched for `n`
    /// sensor periods by its own clock. Panics after `timeout`.
    pub(crate) fn latched_sensor_frames(&mut self, n: usize, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        let mut latched = 0;
        while latched < n {
            while let Some(frame) = self.bus.try_recv().unwrap_or_else(|e| panic!("{e}")) {
                if let Ok((Message::Sensor(s), _)) = decode(&frame, &self.cfg) {
                    latched += usize::from(s.status.deadman_latched);
                }
            }
            assert!(
                Instant::now() < deadline,
                "the node sent {latched} of {n} sensor frames with DeadmanLatched within \
                 {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
