//! ehs-node's `--trace` CSV: one row per sensor tick, read with the `csv`
//! crate by column name.

use std::path::Path;

use anyhow::Context as _;
use serde::{Deserialize, Deserializer};

/// The columns of one trace row the tests use.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
pub struct TraceRow {
    /// The tick's step time on CLOCK_MONOTONIC, ns (`mono_ns`).
    #[serde(rename = "mono_ns")]
    pub at_ns: u64,
    /// The true joint angle, rad.
    pub theta_rad: f64,
    /// The current the node applied, A.
    pub current_a: f64,
    /// The largest current since the previous tick, A.
    pub peak_current_a: f64,
    /// The node state is `Fault` (`node_state`).
    #[serde(rename = "node_state", deserialize_with = "is_fault")]
    pub fault: bool,
    /// How late the tick's step ran, ms (`late_us`).
    #[serde(rename = "late_us", deserialize_with = "us_as_ms")]
    pub late_ms: f64,
}

impl TraceRow {
    /// The step time, ms.
    pub fn at_ms(&self) -> f64 {
        self.at_ns as f64 / 1e6
    }
}

fn is_fault<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
    Ok(String::deserialize(d)? == "Fault")
}

fn us_as_ms<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(f64::deserialize(d)? / 1e3)
}

/// Every row of the trace at `path`; an error on a row that does not have
/// every column of the header.
pub fn read_trace(path: &Path) -> anyhow::Result<Vec<TraceRow>> {
    csv::Reader::from_path(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .deserialize()
        .collect::<Result<_, _>>()
        .with_context(|| format!("in {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_columns_by_name_and_refuses_a_short_row() {
        let path = std::env::temp_dir().join("ehs-vcan-tests-trace.csv");
        let header =
            "mono_ns,theta_rad,omega_rad_s,pl_pa,current_a,peak_current_a,node_state,late_us";
        let rows = "1000000,0.1745,0.005,1289924.6,0.0017,0.0018,Running,250\n\
                    2000000,NaN,0,0,0,0,Fault,0\n";
        std::fs::write(&path, format!("{header}\n{rows}")).unwrap();
        let trace = read_trace(&path).unwrap();
        assert_eq!(trace.len(), 2);
        let first = trace[0];
        assert_eq!((first.at_ns, first.at_ms()), (1_000_000, 1.0));
        assert_eq!((first.theta_rad, first.current_a), (0.1745, 0.0017));
        assert_eq!((first.peak_current_a, first.late_ms), (0.0018, 0.25));
        assert!(!first.fault && trace[1].fault && trace[1].theta_rad.is_nan());

        std::fs::write(&path, format!("{header}\n1000000,0.1,0,0,0,0,Running\n")).unwrap();
        assert!(read_trace(&path).is_err());
    }
}
