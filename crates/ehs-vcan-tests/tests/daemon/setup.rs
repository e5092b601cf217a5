//! Each test's directory, and the configuration ehsd and the node both
//! read; which CPU the real-time loops run on.

use std::path::{Path, PathBuf};

use ehs_config::Config;
use ehs_protocol::ProtocolConfig;
use ehs_vcan_tests::VCAN0;
use ehs_vcan_tests::cpus::{LOOP_CPU, NODE_CPU, can_pin, pin_to};

/// The deadman under test, us (the protocol default; ehsd sends it as TTL).
pub(crate) const DEADMAN_US: u32 = 3_000;

// On a machine with both CPUs (a host with vcan), ehsd (its control thread
// and its supervisor) runs on `LOOP_CPU`, the node and this test on
// `NODE_CPU`; `Ehsd::spawn` starts ehsd on `LOOP_CPU`. The VM of `cargo xtask
// vcan-test` has one CPU: there the priorities order the loops (ehsd's
// control thread at its SCHED_FIFO 80, the node's at
// `ehs_vcan_tests::cpus::NODE_PRIORITY`, the rest at normal priority).

/// A test's directory and the configuration both processes read.
pub(crate) struct Setup {
    pub(crate) dir: PathBuf,
    pub(crate) config: PathBuf,
    pub(crate) socket: PathBuf,
    pub(crate) cfg: ProtocolConfig,
}

impl Setup {
    /// One joint (the top-level sections, node id 1).
    pub(crate) fn new(name: &str) -> Self {
        Self::with_joints(name, "")
    }

    /// The same configuration with `joints` (`[[joint]]` tables) appended.
    pub(crate) fn with_joints(name: &str, joints: &str) -> Self {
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
            r#"# Everything not set here is the shipped default: the protocol's timing
# (sensor and heartbeat timeouts, the 3 ms valve deadman under test; ehsd's
# 3 ms command TTL), arming on 100 valid frames, a deadline fault after 2
# missed deadlines, ehsd's SCHED_FIFO 80.

[bus]
backend = "socketcan"
interface = "{VCAN0}"

[bus.protocol]
rated_current_a = 0.010

[bus.protocol.timing]
valve_deadman_us = {DEADMAN_US}

[safety]
black_box_dir = "{blackbox}"

[realtime]
{cpu}
# The VM's kernel is not PREEMPT_RT: the start-up gate fails, arm anyway
# (flagged degraded).
on_gate_failure = "degraded"

[telemetry]
csv_path = ""

[daemon]
socket_path = "{socket}"
# The SIGSTOP test stops all of ehsd for more than 100 ms: after SIGCONT its
# supervisor may look at the control thread's heartbeat before that thread
# ran again. 0.1 s by default; here more than the stop.
control_stall_s = 0.5
{joints}"#,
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

    /// The protocol of the joint with node id `node_id` (its CAN IDs and data IDs).
    pub(crate) fn node_cfg(&self, node_id: u8) -> ProtocolConfig {
        self.cfg
            .for_node(node_id)
            .unwrap_or_else(|e| panic!("node id {node_id}: {e}"))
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
