//! Shared helpers for the integration tests that need a real vcan interface.
//!
//! Everything here is behind the `vcan` feature, as are the tests under
//! `tests/` (each declared in Cargo.toml with `required-features = ["vcan"]`):
//! a plain `cargo test --workspace` on a kernel without CAN builds none of it.
//! Run them with `cargo xtask vcan-test`, which creates `vcan0` and `vcan1` (in
//! a QEMU VM when the host kernel has no CAN) and passes the paths of the
//! tools and workspace binaries the tests need in environment variables.
#![cfg(feature = "vcan")]

use std::path::PathBuf;

use anyhow::Context as _;
use socketcan::CanInterface;

/// The first virtual CAN interface the runner provides.
pub const VCAN0: &str = "vcan0";
/// The second virtual CAN interface; tests that take an interface down use it.
pub const VCAN1: &str = "vcan1";

/// Creates `iface` as a vcan interface unless it exists, and brings it up.
pub fn ensure_vcan_up(iface: &str) -> anyhow::Result<()> {
    let interface = match CanInterface::open(iface) {
        Ok(interface) => interface,
        Err(_) => CanInterface::create_vcan(iface, None)
            .with_context(|| format!("cannot create vcan interface {iface}"))?,
    };
    interface
        .bring_up()
        .with_context(|| format!("cannot bring {iface} up"))
}

/// Sets `iface` administratively up or down (netlink).
pub fn set_link_up(iface: &str, up: bool) -> anyhow::Result<()> {
    let interface = CanInterface::open(iface).with_context(|| format!("no interface {iface}"))?;
    let changed = if up {
        interface.bring_up()
    } else {
        interface.bring_down()
    };
    changed.with_context(|| format!("cannot set {iface} {}", if up { "up" } else { "down" }))
}

/// The path of a tool or workspace binary the runner passes in `env_var`
/// (e.g. `EHS_CANDUMP`, `EHS_PLANT_BIN`), else `fallback` looked up in `PATH`.
pub fn tool(env_var: &str, fallback: &str) -> PathBuf {
    std::env::var_os(env_var).map_or_else(|| PathBuf::from(fallback), PathBuf::from)
}

/// How many sockets receive every frame of `iface` (the kernel's `rx_all`
/// receive list, e.g. a `candump` without filters). Lets a test wait until a
/// child process is listening before it sends.
pub fn all_frame_receivers(iface: &str) -> anyhow::Result<usize> {
    let path = "/proc/net/can/rcvlist_all";
    let list = std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
    Ok(list
        .lines()
        .filter(|line| line.split_whitespace().next() == Some(iface))
        .count())
}
