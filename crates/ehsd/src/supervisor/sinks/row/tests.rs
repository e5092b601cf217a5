//! The CSV rows are byte for byte those of the hand-written row this table replaced
//! (`ehs-sim identify` and users' scripts read them): [`Before`] is that row, as it was.

use serde::{Serialize, Serializer};

use super::*;
use ehs_loop::estimates::{Estimates, Implausible};
use ehs_loop::telemetry::StateCode;

/// A number written with `N` decimals (`NaN` as `NaN`).
#[derive(Clone, Copy, Debug)]
struct Fixed<const N: usize>(f64);

impl<const N: usize> Serialize for Fixed<N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("{:.*}", N, self.0))
    }
}

/// The telemetry CSV's row before the table of fields.
#[derive(Serialize)]
struct Before {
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
    fault_value: String,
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

fn before(r: &CycleRecord) -> Before {
    let e = &r.estimates;
    Before {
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
        fault_value: r.fault_value.to_string(),
        dead_time_est_s: Fixed(e.dead_time_s),
        flow_gain_est_ratio: Fixed(e.flow_gain_ratio),
        supply_est_pa: Fixed(e.supply_pa),
        inertia_est_kg_m2: Fixed(e.inertia_kg_m2),
        damping_est_nm_s_rad: Fixed(e.damping_nm_s_rad),
        gravity_torque_est_nm: Fixed(e.gravity_torque_nm),
        external_torque_est_nm: Fixed(e.external_torque_nm),
        dead_time_at_limit: u8::from(e.dead_time_at_limit),
        implausible: e.implausible.map_or("", Implausible::name),
        implausible_ratio: Fixed(e.implausible.map_or(f64::NAN, Implausible::ratio)),
    }
}

/// A few records: the default one, a running adaptive law, a latched fault with an
/// implausible estimate, and unusual numbers (infinities, negative zero, huge).
fn records() -> Vec<CycleRecord> {
    let running = CycleRecord {
        cycle: 1234,
        t_s: 1.234,
        state: StateCode::Running,
        theta_meas_rad: 0.123_456_789,
        theta_true_rad: 0.123_4,
        theta_used_rad: -0.000_000_04,
        ref_rad: 0.12,
        current_a: 0.001_234_567_891,
        pl_pa: 2_345_678.6,
        divergence_rad: 1e-9,
        sensor_age_s: 0.002,
        latency_s: 12.5e-6,
        exec_s: 31e-6,
        overruns: 2,
        consecutive_missed: 1,
        rejected_frames: 3,
        estimates: Estimates {
            dead_time_s: 0.101,
            flow_gain_ratio: 0.987_654_3,
            supply_pa: 10.2e6,
            inertia_kg_m2: 1.234_56,
            damping_nm_s_rad: 4.0,
            gravity_torque_nm: 23.456_78,
            external_torque_nm: -0.25,
            dead_time_at_limit: true,
            implausible: None,
        },
        ..CycleRecord::default()
    };
    let faulted = CycleRecord {
        state: StateCode::Faulted,
        fault_code: 204,
        fault_value: 1.51,
        estimates: Estimates {
            implausible: Some(Implausible::Supply(1.51)),
            ..running.estimates
        },
        ..running
    };
    let odd = CycleRecord {
        state: StateCode::EStopped,
        t_s: f64::INFINITY,
        theta_meas_rad: f64::NEG_INFINITY,
        current_a: -0.0,
        pl_pa: 1e300,
        fault_value: 1e21,
        estimates: Estimates {
            implausible: Some(Implausible::FlowGain(-0.8)),
            ..Estimates::default()
        },
        ..CycleRecord::default()
    };
    vec![CycleRecord::default(), running, faulted, odd]
}

fn csv_of(records: &[CycleRecord]) -> String {
    let mut w = RowWriter::new(Vec::new(), vec!["hip".into()]);
    for r in records {
        w.write(r).unwrap();
    }
    w.flush().unwrap();
    String::from_utf8(w.csv.into_inner().unwrap()).unwrap()
}

#[test]
fn rows_are_byte_for_byte_those_of_the_row_before_the_table_then_the_joint() {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in &records() {
        w.serialize(before(r)).unwrap();
    }
    let before_joints = String::from_utf8(w.into_inner().unwrap()).unwrap();
    // Then the joint's name, last.
    let expected: String = before_joints
        .lines()
        .enumerate()
        .map(|(i, line)| format!("{line},{}\n", if i == 0 { "joint" } else { "hip" }))
        .collect();
    assert_eq!(csv_of(&records()), expected);
    assert!(expected.contains(",running,0,0.1234568,"), "{expected}");
}

#[test]
fn a_csv_without_rows_has_no_header_and_the_header_comes_once() {
    assert_eq!(csv_of(&[]), "");
    let text = csv_of(&records());
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("cycle,t_s,state,fault_code,theta_meas_rad,"));
    assert!(header.ends_with(",dead_time_at_limit,implausible,implausible_ratio,joint"));
    assert_eq!(text.matches("cycle,").count(), 1);
    for row in lines {
        assert_eq!(row.split(',').count(), header.split(',').count(), "{row}");
    }
}

#[test]
fn the_estimate_columns_carry_which_estimate_is_implausible_and_its_ratio() {
    let text = csv_of(&records()[3..]);
    assert!(text.contains(",flow_gain,-0.8000"), "{text}");
    assert!(text.contains("\n0,inf,e-stopped,0,-inf,"), "{text}");
}
