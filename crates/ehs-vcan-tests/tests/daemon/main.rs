//! The `ehsd` binary against the `ehs-node` joint node on vcan0: a running
//! daemon killed with SIGKILL, stopped with SIGSTOP for 100 ms, and
//! restarted. The node's 3 ms valve deadman must zero the current, latch, and
//! stay latched: neither a resumed nor a restarted daemon re-energises the
//! valve by itself. Run with `cargo xtask vcan-test` (one test thread: all
//! tests share vcan0).
//!
//! Each test starts one ehs-node and one ehsd on the socketcan backend, arms
//! and starts ehsd through its control socket, waits until ehsd has run 20
//! periods with the valve energised (by its own count), and signals it. That
//! ehsd was then driving the valve, with a non-zero current, is checked on
//! the node's trace. Every wait is for something the processes show (a state
//! or a cycle count in ehsd's status, latched sensor frames from the node on
//! the bus), with a deadline; none is for an amount of wall time. Each test
//! runs once: if ehsd faults before the signal, or the node's deadman trips
//! before it, the test fails and says so (ehsd's state and black box, the
//! node's timing and its last trips).
//!
//! The node runs 0.5 ms steps at SCHED_FIFO (`ehs_vcan_tests::cpus`): below
//! ehsd's control thread, above the test, ehsd's supervisor and the
//! kernel's threads, so that they cannot make its steps late. In the VM
//! (QEMU with virtual time: the guest's clock follows the instructions it
//! runs, so a busy host slows it down but cannot make it late) the node's
//! lateness is then a few microseconds.
//!
//! The evidence is the node's own, on CLOCK_MONOTONIC:
//! - its record: every frame it received or sent, stamped with the time of
//!   the step that polled or sent it (wall clock from one anchor; put on
//!   CLOCK_MONOTONIC through the sensor frames, whose steps the trace rows
//!   carry too): the last command, the emergency of the tripping step, the
//!   DeadmanLatched flag of every sensor frame after it;
//! - its trace: the applied current, the node state and the lateness at
//!   every sensor tick (1 ms).
//!
//! The last valve command was polled in step k: it was not on the bus when
//! step k-1 polled, which was at most one step plus step k's lateness
//! earlier (the steps are on a fixed grid), and not before the last sensor
//! tick before step k (after a stall the node runs its steps back to back).
//! The current is zero from the start of the tripping step j. So `t(j)`
//! minus the later of those two times bounds how long the current outlived
//! the last command; it must be within the deadman plus the node's own
//! lateness at steps k and j (the tolerance of
//! `the_plant_deadman_zeroes_the_current_within_3_ms_of_the_last_command`;
//! no other margin, 0.05 ms for clock reads). On time it is at most the
//! deadman. The emergency frame's figures (time since the poll, by the
//! node's clock) are checked against the record and the same rule.
//!
//! The daemon is driven through its socket from this process (no `ehsctl`
//! process starts, which are slow under the VM's emulation).
//!
//! Files: `setup.rs` (directory, configuration, CPUs), `node.rs` (the
//! ehs-node process and its outputs), `ehsd.rs` (the daemon and its socket),
//! `energise.rs` (driving ehsd to running), `watch.rs` (the node's frames
//! live, to wait on), `trips.rs` (finding and checking the deadman trip),
//! `report.rs` (one measurement per test, printed); one test per file:
//! `sigkill.rs`, `sigstop.rs`, `restart.rs`; and both hips, `bilateral.rs`
//! (two joints, one ehs-node process serving node ids 1 and 2: a SIGKILL,
//! each node's deadman measured on its own trace as above; a stuck valve on
//! node id 1 only, ehsd stops both joints).

mod clock;
mod ehsd;
mod energise;
mod node;
mod report;
mod setup;
mod trips;
mod watch;

mod bilateral;
mod restart;
mod sigkill;
mod sigstop;
