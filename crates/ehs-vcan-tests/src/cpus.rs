//! Which CPU each loop of a vcan test runs on. Under the VM's emulation a
//! 1 kHz loop takes half a guest CPU or more, and two of them on one CPU
//! fall behind their schedules by tens of milliseconds; so on a machine with
//! both CPUs the joint node runs on [`NODE_CPU`] and what drives it (a test's
//! controller loop, or ehsd) on [`LOOP_CPU`].

use std::sync::OnceLock;

use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::unistd::Pid;

/// The CPU of the `ehs-node` node.
pub const NODE_CPU: usize = 0;
/// The CPU of the loop that drives the node.
pub const LOOP_CPU: usize = 1;

/// Whether the test may use both [`NODE_CPU`] and [`LOOP_CPU`]: the
/// affinity of the thread that first asks (before any pinning).
pub fn can_pin() -> bool {
    static BOTH: OnceLock<bool> = OnceLock::new();
    *BOTH.get_or_init(|| {
        sched_getaffinity(Pid::from_raw(0)).is_ok_and(|set| {
            set.is_set(NODE_CPU).unwrap_or(false) && set.is_set(LOOP_CPU).unwrap_or(false)
        })
    })
}

/// Moves this thread (and so the processes it starts from now on) to `cpu`.
pub fn pin_to(cpu: usize) {
    let mut set = CpuSet::new();
    set.set(cpu).expect("valid CPU");
    sched_setaffinity(Pid::from_raw(0), &set)
        .unwrap_or_else(|e| panic!("cannot move to CPU {cpu}: {e}"));
}

/// Runs `f` (which starts a process) with this thread on `cpu`, then puts
/// this thread back on the CPUs it had; without both CPUs, just runs `f`.
pub fn on_cpu<T>(cpu: usize, f: impl FnOnce() -> T) -> T {
    if !can_pin() {
        return f();
    }
    let before = sched_getaffinity(Pid::from_raw(0)).expect("affinity");
    pin_to(cpu);
    let out = f();
    sched_setaffinity(Pid::from_raw(0), &before).expect("restore affinity");
    out
}
