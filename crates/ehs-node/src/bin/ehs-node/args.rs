//! The command line of `ehs-node`.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use ehs_node::faults::{BadAngle, BadAngleKind, FaultConfig};
use ehs_node::valve_fault::ValveFaults;

#[derive(Debug, Parser)]
#[command(
    name = "ehs-node",
    version,
    about = "Simulated valve/joint node of the ehsd hip actuator (see docs/ehs-node.md)"
)]
pub(crate) struct Args {
    /// SocketCAN interface to serve as the joint node, e.g. vcan0.
    #[arg(long, value_name = "IFACE")]
    pub(crate) iface: Option<String>,
    /// Node id (1..=4) to serve on --iface: its CAN IDs and data IDs, and its
    /// `[[joint]]`'s plant and reference if the --config has one with this
    /// node id. Repeat to serve several joints in this one process, each its
    /// own node on one step loop (default: node id 1).
    #[arg(long = "node-id", value_name = "N")]
    pub(crate) node_ids: Vec<u8>,
    /// `memory`: run the node on the in-memory bus, closed around ehsd's own
    /// control loop in this process (needs --duration).
    #[arg(long, value_enum, default_value_t = BusKind::Socketcan)]
    pub(crate) bus: BusKind,
    /// ehsd configuration: its [plant], [bus.protocol], [controller] and
    /// [reference] (the last two with --bus memory); default: the built-in
    /// defaults.
    #[arg(long, value_name = "FILE")]
    pub(crate) config: Option<PathBuf>,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long, value_name = "S", value_parser = positive_seconds)]
    pub(crate) duration: Option<Duration>,
    /// With --bus memory: run in simulated time, as fast as possible.
    #[arg(long)]
    pub(crate) fast: bool,
    /// Write every frame the node receives and sends to FILE (candump log).
    /// With several --node-id, one file per node: FILE with `-nodeN` before
    /// its extension (so for --trace and --stats too).
    #[arg(long, value_name = "FILE")]
    pub(crate) record: Option<PathBuf>,
    /// Write the true plant state at every sensor tick to FILE (CSV).
    #[arg(long, value_name = "FILE")]
    pub(crate) trace: Option<PathBuf>,
    /// Write the run's counters to FILE (JSON) at exit.
    #[arg(long, value_name = "FILE")]
    pub(crate) stats: Option<PathBuf>,
    /// Deadman time, ms (default: the protocol's valve_deadman_us, 3 ms).
    #[arg(long, value_name = "MS")]
    pub(crate) deadman_ms: Option<u32>,
    /// Node step, us: how often it polls the bus, checks the deadman and
    /// advances the plant (100..=1000, dividing 1000; the plant is always
    /// integrated in 100 us substeps).
    #[arg(long, value_name = "US", default_value_t = 100)]
    pub(crate) step_us: u64,
    /// Run the loop at this SCHED_FIFO priority (1..=99), with memory locked
    /// and the stack pre-faulted (default: the normal scheduler).
    #[arg(long, value_name = "PRIO")]
    pub(crate) rt_priority: Option<i32>,
    /// Initial joint angle, deg (default: the reference's angle at t = 0).
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub(crate) initial_angle_deg: Option<f64>,
    #[command(flatten)]
    pub(crate) faults: FaultArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum BusKind {
    /// A SocketCAN interface (--iface).
    Socketcan,
    /// The in-memory bus, with ehsd's control loop in this process.
    Memory,
}

#[derive(Debug, clap::Args)]
#[command(next_help_heading = "Fault injection (on the Sensor stream unless stated)")]
pub(crate) struct FaultArgs {
    /// Inject the faults below into node N only (one of the --node-id's;
    /// default: into every node served).
    #[arg(long, value_name = "N")]
    pub(crate) fault_node: Option<u8>,
    /// Drop every Nth sensor frame.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub(crate) drop_every: u32,
    /// Drop each sensor frame with probability P.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub(crate) drop_fraction: f64,
    /// Seed of the random drops and jitter.
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    pub(crate) seed: u64,
    /// From S seconds on, repeat one alive counter (fresh data, valid CRC).
    #[arg(long, value_name = "S", value_parser = seconds)]
    pub(crate) freeze_counter_after: Option<Duration>,
    /// Corrupt the CRC of every Nth sensor frame.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub(crate) corrupt_crc_every: u32,
    /// Delay each sensor frame by a random 0..=US microseconds (whole node
    /// steps, at most the sensor period less one step).
    #[arg(long, value_name = "US", default_value_t = 0)]
    pub(crate) jitter_us: u64,
    /// From S seconds on, send nothing at all (every stream).
    #[arg(long, value_name = "S", value_parser = seconds)]
    pub(crate) silent_after: Option<Duration>,
    /// Report a wrong angle: out-of-range (3.2767 rad) or invalid (NaN code).
    #[arg(long, value_enum, value_name = "KIND")]
    pub(crate) bad_angle: Option<BadAngleArg>,
    /// When the wrong angle starts, s.
    #[arg(long, value_name = "S", value_parser = seconds, default_value = "0")]
    pub(crate) bad_angle_after: Duration,
    /// From S seconds on, the valve's flow has the opposite sign of the
    /// commanded current (a miswired or reversed valve; acts on the plant).
    #[arg(long, value_name = "S", value_parser = seconds)]
    pub(crate) reversed_valve_after: Option<Duration>,
    /// From S seconds on, the spool stays at its opening then, whatever is
    /// commanded (a stuck valve; acts on the plant).
    #[arg(long, value_name = "S", value_parser = seconds)]
    pub(crate) stuck_valve_after: Option<Duration>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum BadAngleArg {
    OutOfRange,
    Invalid,
}

impl FaultArgs {
    pub(crate) fn valve(&self) -> ValveFaults {
        ValveFaults {
            reversed_after: self.reversed_valve_after,
            stuck_after: self.stuck_valve_after,
        }
    }

    pub(crate) fn config(&self) -> FaultConfig {
        FaultConfig {
            drop_every: self.drop_every,
            drop_fraction: self.drop_fraction,
            seed: self.seed,
            freeze_counter_after: self.freeze_counter_after,
            corrupt_crc_every: self.corrupt_crc_every,
            jitter: Duration::from_micros(self.jitter_us),
            silent_after: self.silent_after,
            bad_angle: self.bad_angle.map(|kind| BadAngle {
                kind: match kind {
                    BadAngleArg::OutOfRange => BadAngleKind::OutOfRange,
                    BadAngleArg::Invalid => BadAngleKind::Invalid,
                },
                after: self.bad_angle_after,
            }),
        }
    }
}

fn seconds(text: &str) -> Result<Duration, String> {
    let s: f64 = text
        .parse()
        .map_err(|_| format!("not a number of seconds: {text}"))?;
    Duration::try_from_secs_f64(s)
        .map_err(|_| format!("must be a finite number >= 0 s, got {text}"))
}

fn positive_seconds(text: &str) -> Result<Duration, String> {
    match seconds(text)? {
        d if d.is_zero() => Err("must be > 0 s".into()),
        d => Ok(d),
    }
}
