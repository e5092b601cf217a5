//! Where and at what priority each loop of a vcan test runs.
//!
//! CPUs: under the VM's emulation without virtual time a 1 kHz loop took half
//! a guest CPU or more, and two of them on one CPU fell behind their
//! schedules by tens of milliseconds; so on a machine with both CPUs the
//! joint node runs on [`NODE_CPU`] and what drives it (a test's controller
//! loop, or ehsd) on [`LOOP_CPU`]. The VM of `cargo xtask vcan-test` has one
//! CPU (QEMU's virtual time, `-icount`, needs a single one): there nothing is
//! pinned, and the priorities below order the loops instead.
//!
//! Priorities: the joint node is hardware of its own on the exoskeleton; on
//! the test machine its loop runs SCHED_FIFO at [`NODE_PRIORITY`], below the
//! controller's control thread (ehsd's `[realtime] priority`, 80 by default)
//! and above every process at normal priority (the test, ehsd's supervisor,
//! kernel threads), so that none of them can make its steps late.

use std::os::unix::fs::MetadataExt as _;
use std::sync::OnceLock;

use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::sys::resource::{Resource, getrlimit};
use nix::unistd::Pid;

/// The CPU of the `ehs-node` node.
pub const NODE_CPU: usize = 0;
/// The CPU of the loop that drives the node.
pub const LOOP_CPU: usize = 1;
/// The SCHED_FIFO priority of the node's loop (`ehs-node --rt-priority`).
pub const NODE_PRIORITY: i32 = 70;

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

/// Whether processes this test starts may run SCHED_FIFO at `priority`:
/// as root, or with an `RLIMIT_RTPRIO` that allows it (as for a member of a
/// real-time group on a laptop).
pub fn may_use_fifo(priority: i32) -> bool {
    // /proc/self belongs to the process's effective user.
    std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0)
        || getrlimit(Resource::RLIMIT_RTPRIO)
            .is_ok_and(|(soft, _)| i32::try_from(soft).map_or(true, |soft| soft >= priority))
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
