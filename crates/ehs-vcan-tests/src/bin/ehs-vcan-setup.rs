//! Creates the vcan interfaces the vcan tests use and brings them up, then
//! checks that a CAN socket opens on each. Exits non-zero with the reason when
//! the kernel cannot provide them.
//!
//! Usage: `ehs-vcan-setup [IFACE...]` (default: vcan0 vcan1).

use std::process::ExitCode;

use ehs_can::{OpenError, SocketCanBus};
use ehs_vcan_tests::{VCAN0, VCAN1, ensure_vcan_up};

fn main() -> ExitCode {
    let mut names: Vec<String> = std::env::args().skip(1).collect();
    if names.is_empty() {
        names = vec![VCAN0.to_owned(), VCAN1.to_owned()];
    }
    for name in &names {
        if let Err(error) = setup(name) {
            eprintln!("ehs-vcan-setup: {error:#}");
            return ExitCode::FAILURE;
        }
        println!("ehs-vcan-setup: {name} is up");
    }
    ExitCode::SUCCESS
}

fn setup(name: &str) -> anyhow::Result<()> {
    match SocketCanBus::open(name, &[]) {
        Ok(_) => return Ok(()),
        // Without CAN sockets a vcan is useless: report that, not a netlink error.
        Err(error @ OpenError::NoCanSupport { .. }) => return Err(error.into()),
        Err(_) => ensure_vcan_up(name)?,
    }
    SocketCanBus::open(name, &[])?;
    Ok(())
}
