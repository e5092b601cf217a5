//! The harness the integration tests that need a real vcan interface share:
//! the interfaces ([`iface`]), child processes ([`process`]), the CPUs of
//! their loops ([`cpus`]), candump logs ([`candump`]) and ehs-node's trace
//! CSV ([`trace`]). What only one test
//! binary uses lives with it under `tests/`.
//!
//! Everything here is behind the `vcan` feature, as are the tests under
//! `tests/` (each declared in Cargo.toml with `required-features = ["vcan"]`):
//! a plain `cargo test --workspace` on a kernel without CAN builds none of it.
//! Run them with `cargo xtask vcan-test`, which creates `vcan0` and `vcan1` (in
//! a QEMU VM when the host kernel has no CAN) and passes the paths of the
//! tools and workspace binaries the tests need in environment variables.
#![cfg(feature = "vcan")]

pub mod candump;
pub mod cpus;
pub mod iface;
pub mod process;
pub mod trace;

use std::path::PathBuf;

pub use candump::{Candump, LoggedFrame};
pub use iface::{all_frame_receivers, ensure_vcan_up, set_link_up};
pub use process::Proc;
pub use trace::{TraceRow, read_trace};

/// The first virtual CAN interface the runner provides.
pub const VCAN0: &str = "vcan0";
/// The second virtual CAN interface; tests that take an interface down use it.
pub const VCAN1: &str = "vcan1";

/// The path of a tool or workspace binary the runner passes in `env_var`
/// (e.g. `EHS_CANDUMP`, `EHS_NODE_BIN`), else `fallback` looked up in `PATH`.
pub fn tool(env_var: &str, fallback: &str) -> PathBuf {
    std::env::var_os(env_var).map_or_else(|| PathBuf::from(fallback), PathBuf::from)
}

/// The 11-bit ID of a standard frame; `None` for an extended one.
pub fn standard_id(frame: &ehs_can::Frame) -> Option<u16> {
    use ehs_can::embedded_can::Frame as _;
    match frame.id() {
        ehs_can::Id::Standard(id) => Some(id.as_raw()),
        ehs_can::Id::Extended(_) => None,
    }
}
