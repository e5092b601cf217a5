//! Safety logic of ehsd, free of I/O and allocation so that it runs on the control
//! thread and can be tested exhaustively: fault kinds with codes and stop categories,
//! trip and soft limits with the current limiter, and the latched safety state machine.

mod fault;
mod limits;
mod machine;
mod params;

pub use fault::{Fault, FaultKind, StopCategory};
pub use limits::{JointReading, Limits, LimitsParams};
pub use machine::{Drive, Machine, MachineParams, Refusal, Request, State};
pub use params::SafetyParams;
