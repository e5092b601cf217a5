//! ehs-node's error for a missing or down interface.

use std::process::Command;

use ehs_vcan_tests::{VCAN1, set_link_up};

use crate::node::plant_bin;

#[test]
fn the_plant_names_a_missing_or_down_interface_and_exits_non_zero() {
    let run = |iface: &str| {
        Command::new(plant_bin())
            .args(["--iface", iface, "--duration", "0.1"])
            .output()
            .expect("runs")
    };
    let missing = run("vcan9");
    assert_eq!(missing.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&missing.stderr).trim(),
        "ehs-node: error: no such CAN interface 'vcan9'"
    );
    set_link_up(VCAN1, false).expect("set vcan1 down");
    let down = run(VCAN1);
    set_link_up(VCAN1, true).expect("set vcan1 up");
    assert_eq!(down.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&down.stderr).trim(),
        "ehs-node: error: interface vcan1 is down"
    );
}
