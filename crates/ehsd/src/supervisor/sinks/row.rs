//! One period as a row of the telemetry CSV and the black box, written with the `csv`
//! crate: the columns are the fields' names, each number at a fixed precision.

use serde::{Serialize, Serializer};

use ehs_loop::telemetry::{CycleRecord, StateCode};

/// A number written with `N` decimals (`NaN` as `NaN`).
#[derive(Clone, Copy, Debug)]
struct Fixed<const N: usize>(f64);

impl<const N: usize> Serialize for Fixed<N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("{:.*}", N, self.0))
    }
}

/// A number written as Rust prints it (shortest exact form).
#[derive(Clone, Copy, Debug)]
struct Shortest(f64);

impl Serialize for Shortest {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&self.0)
    }
}

/// The CSV columns of a [`CycleRecord`], in order.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Row {
    cycle: u64,
    t_s: Fixed<6>,
    state: StateCode,
    fault_code: u16,
    theta_meas_rad: Fixed<7>,
    theta_true_rad: Fixed<7>,
    theta_used_rad: Fixed<7>,
    ref_rad: Fixed<7>,
    current_a: Fixed<9>,
    pl_pa: Fixed<0>,
    divergence_rad: Fixed<7>,
    sensor_age_s: Fixed<6>,
    latency_s: Fixed<9>,
    exec_s: Fixed<9>,
    overruns: u64,
    consecutive_missed: u32,
    rejected_frames: u32,
    fault_value: Shortest,
    dead_time_est_s: Fixed<6>,
    flow_gain_est_ratio: Fixed<5>,
    supply_est_pa: Fixed<0>,
    inertia_est_kg_m2: Fixed<5>,
    damping_est_nm_s_rad: Fixed<4>,
    gravity_torque_est_nm: Fixed<4>,
    external_torque_est_nm: Fixed<4>,
    dead_time_at_limit: u8,
    implausible: &'static str,
    implausible_ratio: Fixed<4>,
}

impl From<&CycleRecord> for Row {
    fn from(r: &CycleRecord) -> Self {
        let e = &r.estimates;
        Self {
            cycle: r.cycle,
            t_s: Fixed(r.t_s),
            state: r.state,
            fault_code: r.fault_code,
            theta_meas_rad: Fixed(r.theta_meas_rad),
            theta_true_rad: Fixed(r.theta_true_rad),
            theta_used_rad: Fixed(r.theta_used_rad),
            ref_rad: Fixed(r.ref_rad),
            current_a: Fixed(r.current_a),
            pl_pa: Fixed(r.pl_pa),
            divergence_rad: Fixed(r.divergence_rad),
            sensor_age_s: Fixed(r.sensor_age_s),
            latency_s: Fixed(r.latency_s),
            exec_s: Fixed(r.exec_s),
            overruns: r.overruns,
            consecutive_missed: r.consecutive_missed,
            rejected_frames: r.rejected_frames,
            fault_value: Shortest(r.fault_value),
            dead_time_est_s: Fixed(e.dead_time_s),
            flow_gain_est_ratio: Fixed(e.flow_gain_ratio),
            supply_est_pa: Fixed(e.supply_pa),
            inertia_est_kg_m2: Fixed(e.inertia_kg_m2),
            damping_est_nm_s_rad: Fixed(e.damping_nm_s_rad),
            gravity_torque_est_nm: Fixed(e.gravity_torque_nm),
            external_torque_est_nm: Fixed(e.external_torque_nm),
            dead_time_at_limit: u8::from(e.dead_time_at_limit),
            implausible: e.implausible.name(),
            implausible_ratio: Fixed(e.implausible_ratio),
        }
    }
}

/// A CSV writer of [`Row`]s on `w` (the header comes with the first row).
pub fn writer<W: std::io::Write>(w: W) -> csv::Writer<W> {
    csv::Writer::from_writer(w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_control::{Estimates, Implausible};
    use ehs_loop::estimates::EstimateRecord;

    fn csv_of(records: &[CycleRecord]) -> String {
        let mut w = writer(Vec::new());
        for r in records {
            w.serialize(Row::from(r)).unwrap();
        }
        String::from_utf8(w.into_inner().unwrap()).unwrap()
    }

    #[test]
    fn csv_row_has_a_field_per_header_column() {
        let text = csv_of(&[CycleRecord::default()]);
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        let row = lines.next().unwrap();
        assert_eq!(row.split(',').count(), header.split(',').count());
        assert!(header.starts_with("cycle,t_s,state,fault_code,theta_meas_rad,"));
        assert!(header.ends_with(",dead_time_at_limit,implausible,implausible_ratio"));
    }

    #[test]
    fn the_estimate_columns_carry_which_estimate_is_implausible_and_its_ratio() {
        let r = CycleRecord {
            estimates: EstimateRecord::from(Estimates {
                implausible: Some(Implausible::FlowGain(-0.8)),
                ..Estimates::default()
            }),
            ..CycleRecord::default()
        };
        let text = csv_of(&[r]);
        assert!(text.contains(",flow_gain,-0.8000"), "{text}");
        assert!(
            text.contains("\n0,0.000000,disabled,0,0.0000000,"),
            "{text}"
        );
    }
}
