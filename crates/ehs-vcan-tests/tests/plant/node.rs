//! The node under test: the `ehs-node` process on vcan0, and this test
//! process's controller-side link to it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use ehs_can::SocketCanBus;
use ehs_link::{ControllerLink, controller_receive_ids};
use ehs_node::clock::monotonic_now;
use ehs_protocol::ProtocolConfig;
use ehs_vcan_tests::{Proc, VCAN0, tool};
use nix::sys::signal::Signal;

/// The protocol's command and sensor period.
pub(crate) const PERIOD: Duration = Duration::from_millis(1);
/// The node's step in the VM (see the module documentation).
pub(crate) const NODE_STEP: Duration = Duration::from_millis(1);

/// A file of this test binary in the temporary directory.
pub(crate) fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("ehs-vcan-plant-{name}"))
}

/// The ehs-node binary.
pub(crate) fn plant_bin() -> PathBuf {
    tool("EHS_NODE_BIN", "ehs-node")
}

/// The ehs-node process on vcan0; killed on drop if still running.
pub(crate) struct Plant {
    proc: Proc,
}

impl Plant {
    /// Starts ehs-node with `args`, its output in `tmp("{tag}-plant.log")`.
    pub(crate) fn spawn(tag: &str, args: &[&str]) -> Self {
        let step_us = NODE_STEP.as_micros().to_string();
        let mut command = Command::new(plant_bin());
        command
            .args(["--iface", VCAN0, "--step-us", &step_us])
            .args(args);
        let log = tmp(&format!("{tag}-plant.log"));
        let proc = Proc::spawn("ehs-node", &mut command, log).expect("ehs-node starts");
        Self { proc }
    }

    /// Stops the plant with SIGTERM (it then writes its outputs); panics
    /// unless it exits successfully.
    pub(crate) fn stop(mut self) {
        self.proc.signal(Signal::SIGTERM).expect("signal ehs-node");
        let status = self
            .proc
            .wait(Duration::from_secs(20))
            .expect("ehs-node exits");
        assert!(
            status.success(),
            "ehs-node failed ({status}):\n{}",
            self.proc.log_tail()
        );
    }
}

/// A controller-side link on vcan0.
pub(crate) fn controller_link(cfg: &ProtocolConfig) -> ControllerLink<SocketCanBus> {
    let bus =
        SocketCanBus::open(VCAN0, &controller_receive_ids(cfg)).unwrap_or_else(|e| panic!("{e}"));
    ControllerLink::new(bus, cfg).expect("valid protocol config")
}

/// Polls until the plant's first sensor frame arrives.
pub(crate) fn wait_for_plant(link: &mut ControllerLink<SocketCanBus>) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while link.latest_sensor().is_none() {
        assert!(
            Instant::now() < deadline,
            "no sensor frame from ehs-node within 10 s"
        );
        std::thread::sleep(Duration::from_millis(1));
        link.poll(monotonic_now().expect("clock"));
    }
}

/// The plant's `--stats` JSON.
pub(crate) fn stats(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("stats JSON")
}

/// Writes a configuration file for the plant.
pub(crate) fn write_config(name: &str, text: &str) -> PathBuf {
    let path = tmp(name);
    std::fs::write(&path, text).expect("config");
    path
}
