//! The `ehsd` binary against the `ehs-node` joint node on vcan0: a running
//! daemon killed with SIGKILL, stopped with SIGSTOP for 100 ms, and
//! restarted. The node's 3 ms valve deadman must zero the current, latch, and
//! stay latched: neither a resumed nor a restarted daemon re-energises the
//! valve by itself. Run with `cargo xtask vcan-test` (one test thread: all
//! tests share vcan0).
//!
//! Each attempt starts a fresh ehs-node and ehsd on the socketcan backend,
//! arms and starts ehsd through its control socket once for a warm-up
//! (200 ms, then `stop`), arms and starts it again (`start` is repeated
//! until ehsd has armed, so that the armed daemon waits for one request at
//! most),
//! and signals it 20 ms after it accepted the start. That ehsd was then
//! driving the valve, with a non-zero current, is checked on the node's
//! trace.
//!
//! The node runs 0.5 ms steps. A 10 kHz node loop (the default) cannot keep
//! up under the VM's emulation; with the 1 ms steps of `tests/plant/` the
//! node trips when any one step finds no new command (it trips in the step
//! that would end within one step of the deadline), which two
//! unsynchronised 1 kHz loops in the VM do several times a second. With
//! 0.5 ms steps it trips 2-3 ms after the last command, on time. In the VM
//! this loop takes about half a CPU and mostly runs behind its schedule,
//! its steps then back to back; the deadman is timed on the clock, so that
//! lateness only widens the tolerance below. The node is not SCHED_FIFO:
//! as a real-time thread next to ehsd's it starved the CPU's softirq
//! thread, which then delivered the CAN frames of both in bursts; on a CPU
//! of its own it took all of that CPU whenever it ran behind, and ehsd (its
//! supervisor there) did not start within 20 s.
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
//! no other VM margin, 0.05 ms for clock reads). On time it is at most the
//! deadman. The emergency frame's figures (time since the poll, by the
//! node's clock) are checked against the record and the same rule. A
//! measurement that the node's lateness leaves above 3 ms is repeated once.
//!
//! In the VM a stall of ehsd longer than about 2 ms trips the node's deadman
//! on its own (the deadman is what is under test and stays 3 ms), and ehsd
//! then faults. A try in which that happened before the signal is reset
//! and repeated, an attempt whose node had tripped before the signal is
//! repeated with fresh processes (up to `ATTEMPTS`), as the closed-loop test
//! in `tests/plant/` does; a spoiled attempt is reported, never counted.
//! To keep such stalls rare, ehsd runs on one CPU and the node and this test
//! on the other (see `setup.rs`), the daemon is driven through its socket from this
//! process (no `ehsctl` process starts, which are slow under the VM's
//! emulation), and each ehsd process runs the controller once before it is
//! measured.
//!
//! Files: `setup.rs` (directory, configuration, CPUs), `node.rs` (the
//! ehs-node process and its outputs), `ehsd.rs` (the daemon and its socket),
//! `energise.rs` (driving ehsd to running), `trips.rs` (finding and checking
//! the deadman trip), `attempts.rs` (repeating spoiled attempts); one test
//! per file: `sigkill.rs`, `sigstop.rs`, `restart.rs`.

mod attempts;
mod clock;
mod ehsd;
mod energise;
mod node;
mod setup;
mod trips;

mod restart;
mod sigkill;
mod sigstop;
