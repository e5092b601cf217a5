//! `ehs-sim identify`: the dead time and the model's identifiable parameter groups from
//! a rig's log (`docs/identification.md`).

pub mod estimate;
pub mod log;
pub mod lsq;
pub mod mechanics;
pub mod pressure;
