//! The offline simulator behind `ehs-sim`: closed-loop runs of the controllers against
//! the nonlinear plant with output dead time, their metrics, parameter mismatch, and the
//! reports (CSV, JSON, plots).

pub mod closed_loop;
pub mod metrics;
pub mod mismatch;
pub mod paper;
pub mod replay;
pub mod report;
pub mod study;
