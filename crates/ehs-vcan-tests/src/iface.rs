//! The vcan interfaces: creating them, taking them up and down, and who
//! listens on them.

use anyhow::Context as _;
use socketcan::CanInterface;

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
