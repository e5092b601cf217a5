//! Behaviour of every trajectory through the public API.

mod blend;
mod checked;
mod common;
mod csv_path;
mod csv_range;
mod excitation;
mod finite;
mod gait;
mod phase;
mod reference_params;
mod sine;
mod steps;
