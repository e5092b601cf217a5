//! SIGKILL of a running ehsd: the node's deadman zeroes the current within
//! 3 ms of the last command and stays latched.

use std::os::unix::process::ExitStatusExt as _;
use std::time::Duration;

use nix::sys::signal::Signal;

use crate::clock::mono_ns;
use crate::energise::{black_box, energise};
use crate::node::node_load;
use crate::report::{measure, report};
use crate::setup::Setup;
use crate::trips::{check_trip, deadman_trip};
use crate::watch::Watch;

/// Sensor periods the node runs latched after the kill before it is stopped
/// (by its own clock: 50 ms at 1 kHz).
const LATCHED_PERIODS: usize = 50;

#[test]
fn sigkill_of_a_running_ehsd_makes_the_node_deadman_zero_the_current_within_3_ms() {
    let setup = Setup::new("sigkill");
    measure("SIGKILL", || {
        let (plant, mut ehsd) = energise(&setup, "run")?;
        let ehsd_cpu = ehsd.proc.cpu_share();
        let mut watch = Watch::open(&setup.cfg);
        let killed_ns = mono_ns();
        ehsd.proc.signal(Signal::SIGKILL).expect("signal ehsd");
        let status = ehsd.proc.wait(Duration::from_secs(10)).expect("ehsd exits");
        assert_eq!(status.signal(), Some(libc::SIGKILL), "ehsd exit: {status}");
        watch.latched_sensor_frames(LATCHED_PERIODS, Duration::from_secs(10));
        let node = plant.stop();
        let trip = deadman_trip(&node, killed_ns, "SIGKILL")
            .map_err(|e| format!("{e} [{}]", black_box(&setup)))?;
        report(&format!(
            "SIGKILL of ehsd (requests took {}; ehsd {:.0} % of a CPU; {}): {}",
            ehsd.request_times(),
            ehsd_cpu * 100.0,
            node_load(&node),
            trip.summary()
        ));
        check_trip(&trip, &node, &setup, "SIGKILL");
        let later = node.commands().filter(|(at, _)| *at > trip.trip_ns).count();
        assert_eq!(later, 0, "valve commands after ehsd was killed");
        Ok(())
    });
}
