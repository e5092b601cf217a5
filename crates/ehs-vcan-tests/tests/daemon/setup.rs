//! Each test's directory, and the configuration ehsd and the node both
//! read; which CPU the real-time loops run on.

use std::path::{Path, PathBuf};

use ehs_config::Config;
use ehs_protocol::ProtocolConfig;
use ehs_vcan_tests::VCAN0;
use ehs_vcan_tests::cpus::{LOOP_CPU, NODE_CPU, can_pin, pin_to};

/// The deadman under test, us (the protocol default; ehsd sends it as TTL).
pub(crate) const DEADMAN_US: u32 = 3_000;

// ehsd (its control thread and its supervisor) runs on `LOOP_CPU`, the
// node and this test on `NODE_CPU`, on a machine that has both. Under
// the VM's emulation ehsd's control thread takes about 40 % of a CPU, its
// supervisor as much again, and the node's loop about 50 %. With the node
// next to ehsd's control thread the node (not SCHED_FIFO: as one it takes
// all it can get when it runs behind) fell 15 ms behind while ehsd was
// arming, which faulted E101 in every try of a CI run; with ehsd's
// supervisor next to the node, the node ran 10-20 ms behind. A stall of the
// node alone delays its sensor frames but never trips its deadman (it polls
// the queued commands before it checks it). `Ehsd::spawn` starts ehsd on
// `LOOP_CPU`.

/// A test's directory and the configuration both processes read.
pub(crate) struct Setup {
    pub(crate) dir: PathBuf,
    pub(crate) config: PathBuf,
    pub(crate) socket: PathBuf,
    pub(crate) cfg: ProtocolConfig,
}

impl Setup {
    pub(crate) fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("ehs-vcan-daemon-{name}"));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).expect("remove old test directory");
        }
        std::fs::create_dir_all(&dir).expect("test directory");
        let socket = dir.join("ehsd.sock");
        let config = dir.join("ehsd.toml");
        let pinned = can_pin();
        if pinned {
            pin_to(NODE_CPU);
        }
        let cpu = if pinned {
            format!("cpu = {LOOP_CPU} # ehsd's CPU (tests/daemon/setup.rs)")
        } else {
            String::new()
        };
        // ehsd reads all of it, ehs-node its [plant] and [bus.protocol] (so
        // both use the same IDs, periods and 3 ms deadman). Everything not
        // set here is the shipped default.
        let text = format!(
            r#"# The VM (software emulation on a shared host) stalls processes for 10 to
# 100 ms and more at times. The settings marked VM only keep ehsd from
# faulting on such a stall of the node (sensor frames late, the protocol's
# maximum is 15 sensor periods; heartbeats late) or of its own loop, keep the
# node from latching a lost controller heartbeat on a stall of ehsd, and let
# ehsd arm on 5 frames in a row (each period without a fresh frame restarts
# the count).
# The valve deadman under test keeps its 3 ms (and ehsd its 3 ms command
# TTL); a stall of ehsd of more than 2 ms still trips it (see
# tests/daemon/).

[bus]
backend = "socketcan"
interface = "{VCAN0}"

[bus.protocol]
rated_current_a = 0.010

[bus.protocol.timing]
sensor_timeout_us = 15000 # VM only
heartbeat_timeout_us = 300000 # VM only (15 heartbeat periods; 5 by default)
valve_deadman_us = {DEADMAN_US}

[safety]
arm_valid_frames = 5 # VM only
black_box_dir = "{blackbox}"

[realtime]
max_consecutive_overruns = 1000 # VM only
{cpu}
# The VM's kernel is not PREEMPT_RT: the start-up gate fails, arm anyway
# (flagged degraded).
on_gate_failure = "degraded"

[telemetry]
csv_path = ""

[daemon]
socket_path = "{socket}"
"#,
            blackbox = dir.join("blackbox").display(),
            socket = socket.display(),
        );
        std::fs::write(&config, text).expect("config");
        let cfg = Config::load(&config)
            .unwrap_or_else(|e| panic!("{e}"))
            .protocol();
        assert_eq!(cfg.timing.valve_deadman_us, DEADMAN_US);
        Self {
            dir,
            config,
            socket,
            cfg,
        }
    }

    pub(crate) fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    pub(crate) fn deadman_ms(&self) -> f64 {
        f64::from(self.cfg.timing.valve_deadman_us) / 1e3
    }
}

pub(crate) fn utf8(path: &Path) -> &str {
    path.to_str().expect("UTF-8 path")
}
