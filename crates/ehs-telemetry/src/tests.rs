use schemars::JsonSchema;
use schemars::generate::SchemaSettings;

use super::*;

/// The schema of what is serialized.
fn schema<T: JsonSchema>() -> serde_json::Value {
    let generator = SchemaSettings::draft2020_12()
        .for_serialize()
        .into_generator();
    serde_json::to_value(generator.into_root_schema_for::<T>()).unwrap()
}

#[test]
fn absent_values_are_left_out_and_the_rest_are_numbers() {
    let t = Telemetry {
        cycle: 7,
        t_s: 0.007,
        state_code: Some(3),
        ref_rad: finite(0.1),
        theta_true_rad: finite(f64::NAN),
        current_a: finite(f64::INFINITY),
        ..Telemetry::default()
    };
    let v = serde_json::to_value(&t).unwrap();
    let o = v.as_object().unwrap();
    let keys: Vec<&str> = o.keys().map(String::as_str).collect();
    assert_eq!(keys, ["cycle", "ref_rad", "state_code", "t_s"]);
    assert!(o.values().all(serde_json::Value::is_number));
    assert_eq!(serde_json::from_value::<Telemetry>(v).unwrap(), t);
}

#[test]
fn the_schema_names_every_field_and_requires_only_cycle_and_time() {
    let schema = schema::<Telemetry>();
    let properties = schema["properties"].as_object().unwrap();
    let full = Telemetry {
        state_code: Some(0),
        fault_code: Some(0),
        fault_value: Some(0.0),
        ref_rad: Some(0.0),
        theta_meas_rad: Some(0.0),
        theta_true_rad: Some(0.0),
        theta_used_rad: Some(0.0),
        error_rad: Some(0.0),
        error_used_rad: Some(0.0),
        current_a: Some(0.0),
        pl_pa: Some(0.0),
        pl_true_pa: Some(0.0),
        disturbance_nm: Some(0.0),
        divergence_rad: Some(0.0),
        dead_time_est_s: Some(0.0),
        flow_gain_est_ratio: Some(0.0),
        supply_est_pa: Some(0.0),
        inertia_est_kg_m2: Some(0.0),
        damping_est_nm_s_rad: Some(0.0),
        gravity_torque_est_nm: Some(0.0),
        external_torque_est_nm: Some(0.0),
        dead_time_at_limit: Some(0),
        implausible_code: Some(0),
        implausible_ratio: Some(0.0),
        sensor_age_s: Some(0.0),
        latency_s: Some(0.0),
        exec_s: Some(0.0),
        consecutive_missed: Some(0),
        overruns: Some(0),
        rejected_frames: Some(0),
        ..Telemetry::default()
    };
    let fields = serde_json::to_value(&full).unwrap();
    let fields = fields.as_object().unwrap();
    assert_eq!(
        properties.keys().collect::<Vec<_>>(),
        fields.keys().collect::<Vec<_>>()
    );
    for (name, p) in properties {
        assert!(
            p["description"].as_str().is_some_and(|d| !d.is_empty()),
            "{name} has no description"
        );
    }
    assert_eq!(schema["required"], serde_json::json!(["cycle", "t_s"]));
}

#[test]
fn events_name_their_kind_in_snake_case() {
    let e = Event {
        t_s: 1.5,
        kind: EventKind::Fault,
        state: StateCode::Faulted,
        fault_code: 304,
        text: "E304 torque limit".into(),
    };
    let v = serde_json::to_value(&e).unwrap();
    assert_eq!(v["kind"], "fault");
    assert_eq!(v["state"], "faulted");
    assert_eq!(serde_json::from_value::<Event>(v).unwrap(), e);
    let schema = serde_json::to_string(&schema::<Event>()).unwrap();
    for k in ["state", "fault", "command", "reload", "sink"] {
        assert!(
            schema.contains(&format!("\"const\":\"{k}\"")),
            "{k} missing: {schema}"
        );
    }
}

#[test]
fn the_table_lists_every_message_field_once_in_order() {
    let schema = schema::<Telemetry>();
    let properties: std::collections::BTreeSet<&str> = schema["properties"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let names: std::collections::BTreeSet<&str> = FIELDS.iter().map(|f| f.name).collect();
    assert_eq!(names.len(), FIELDS.len(), "a field twice");
    assert_eq!(names, properties);
    assert!(
        FIELDS
            .iter()
            .all(|f| !f.unit.is_empty() && !f.doc.is_empty())
    );
    let state = FIELDS.iter().find(|f| f.name == "state_code").unwrap();
    assert_eq!(state.csv, Some("state"));
    assert!(
        state.doc.starts_with("Safety state: 0 disabled"),
        "{}",
        state.doc
    );
}

#[test]
fn the_csv_columns_are_the_daemons_as_they_always_were() {
    let columns: Vec<&str> = csv_columns().collect();
    assert_eq!(
        columns.join(","),
        "cycle,t_s,state,fault_code,theta_meas_rad,theta_true_rad,theta_used_rad,ref_rad,\
         current_a,pl_pa,divergence_rad,sensor_age_s,latency_s,exec_s,overruns,\
         consecutive_missed,rejected_frames,fault_value,dead_time_est_s,flow_gain_est_ratio,\
         supply_est_pa,inertia_est_kg_m2,damping_est_nm_s_rad,gravity_torque_est_nm,\
         external_torque_est_nm,dead_time_at_limit,implausible,implausible_ratio"
    );
}

#[test]
fn the_line_has_its_columns_in_order_and_reads_missing_keys_as_nan() {
    let names: Vec<&str> = LINE_COLUMNS.iter().map(|c| c.name).collect();
    assert_eq!(
        names,
        [
            "t_s",
            "state",
            "theta_deg",
            "ref_deg",
            "current_ma",
            "pl_mpa",
            "latency_us",
            "exec_us",
            "divergence_deg",
            "dead_time_est_s"
        ]
    );
    let line: TelemetryLine =
        serde_json::from_str(r#"{"t_s":1.5,"state":"running","theta_deg":null}"#).unwrap();
    assert_eq!(line.state, StateCode::Running);
    assert!(line.theta_deg.is_nan() && line.dead_time_est_s.is_nan());
    assert_eq!(line.values()[0], LineValue::Num(1.5));
    assert_eq!(line.values()[1], LineValue::Text("running"));
}

#[test]
fn the_estimates_fill_the_estimate_fields_and_codes() {
    let mut t = Telemetry::default();
    t.set_estimates(&Estimates::default());
    assert_eq!(
        t,
        Telemetry::default(),
        "a law that does not estimate: all absent"
    );
    t.set_estimates(&Estimates {
        dead_time_s: 0.1,
        supply_pa: 1.1e7,
        implausible: Some(Implausible::Supply(1.5)),
        ..Estimates::default()
    });
    assert_eq!(t.dead_time_est_s, Some(0.1));
    assert_eq!(t.supply_est_pa, Some(1.1e7));
    assert_eq!(t.flow_gain_est_ratio, None);
    assert_eq!(
        (t.dead_time_at_limit, t.implausible_code),
        (Some(0), Some(2))
    );
    assert_eq!(t.implausible_ratio, Some(1.5));
}

#[test]
fn an_implausible_estimate_is_named_in_json_by_its_csv_name() {
    let e = Implausible::FlowGain(-0.8);
    let v = serde_json::to_value(e).unwrap();
    assert_eq!(
        v,
        serde_json::json!({"estimate": "flow_gain", "ratio": -0.8})
    );
    assert_eq!(serde_json::from_value::<Implausible>(v).unwrap(), e);
    assert_eq!((e.code(), e.name(), e.ratio()), (1, "flow_gain", -0.8));
    assert_eq!(Implausible::code_of(None), 0);
    assert_eq!(e.to_string(), "flow gain -0.800 of the model's");
}

#[test]
fn state_codes_round_trip_and_unknown_is_faulted() {
    for (i, s) in StateCode::ALL.into_iter().enumerate() {
        assert_eq!(usize::from(s.code()), i);
        assert_eq!(StateCode::from_code(s.code()), s);
        assert_eq!(serde_json::to_value(s).unwrap(), s.name());
    }
    assert_eq!(StateCode::from_code(200), StateCode::Faulted);
    assert_eq!(StateCode::EStopped.name(), "e-stopped");
}

#[test]
fn the_latency_summary_nests_its_percentiles_and_reads_null_as_nan() {
    let l = LatencyStats {
        cycles: 3,
        wakeup_latency_us: Percentiles {
            p50: f64::NAN,
            ..Percentiles::default()
        },
        ..LatencyStats::default()
    };
    let v = serde_json::to_value(l).unwrap();
    assert_eq!(v["wakeup_latency_us"]["p50"], serde_json::Value::Null);
    assert_eq!(v["exec_time_us"]["max"], 0.0);
    let back: LatencyStats = serde_json::from_value(v).unwrap();
    assert!(back.wakeup_latency_us.p50.is_nan());
}
