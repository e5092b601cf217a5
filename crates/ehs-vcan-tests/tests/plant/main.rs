//! The `ehs-node` binary as the joint node on vcan0, against ehsd's own control
//! loop (and raw frames) in this test process.
//! Run with `cargo xtask vcan-test`.
//!
//! In the VM (software emulation on a shared 2-core host) timing is
//! functional, not a latency figure: a 1 kHz loop there wakes 0.2 ms late
//! at the median and 2-6 ms late at the 99th percentile, with stalls of
//! 10-40 ms (measured with this suite's loops). The tests therefore
//! - run the node with 1 ms steps (`NODE_STEP`; a 10 kHz loop cannot keep
//!   up under emulation);
//! - time the deadman on CLOCK_MONOTONIC of both processes (candump's
//!   kernel timestamps jitter by about 1 ms in the VM) and allow only the
//!   node's own reported lateness on top of the 3 ms;
//! - give the closed loop timeouts longer than most VM stalls (a longer one
//!   fails the test: nothing is repeated);
//! - count rates on each sender's own schedule, not on the wall clock.
//!
//! Each test prints what it measured (libtest shows it when a test fails).
//!
//! Files: `node.rs` (the ehs-node process and the controller-side link),
//! `controller.rs` (ehsd's loop against it), `commands.rs` (raw valve commands);
//! one test per file: `closed_loop.rs`,
//! `deadman.rs`, `rejection.rs`, `rates.rs`, `interface.rs`.

mod commands;
mod controller;
mod node;

mod closed_loop;
mod deadman;
mod interface;
mod rates;
mod rejection;
