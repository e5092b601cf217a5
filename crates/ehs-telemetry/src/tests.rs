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
        state_code: 6,
        state: "faulted".into(),
        fault_code: 304,
        text: "E304 torque limit".into(),
    };
    let v = serde_json::to_value(&e).unwrap();
    assert_eq!(v["kind"], "fault");
    assert_eq!(serde_json::from_value::<Event>(v).unwrap(), e);
    let schema = serde_json::to_string(&schema::<Event>()).unwrap();
    for k in ["state", "fault", "command", "reload", "sink"] {
        assert!(
            schema.contains(&format!("\"const\":\"{k}\"")),
            "{k} missing: {schema}"
        );
    }
}
