//! The protocol's wire forms, round trips and rejections.

use super::*;
use crate::status::{FaultInfo, Percentiles, Status, TelemetryLine, WarningInfo};

fn summary(base: f64) -> Percentiles {
    Percentiles {
        p50: base,
        p99: base * 2.0,
        p999: base * 3.0,
        max: base * 4.0,
    }
}

fn status(fault: Option<FaultInfo>) -> Status {
    Status {
        state: ehs_telemetry::StateCode::Faulted,
        fault,
        degraded: true,
        uptime_s: 12.5,
        cycles: 12_500,
        overruns: 3,
        trajectory: "/data/walk.csv".into(),
        config_path: "/etc/ehsd/ehsd.toml".into(),
        last_reload: Some("2025-01-02T03:04:05Z".into()),
        wakeup_latency_us: summary(10.0),
        exec_time_us: summary(20.0),
        theta_deg: 12.25,
        ref_deg: 12.5,
        current_ma: -3.75,
        divergence_deg: 0.5,
        estimates: ehs_telemetry::Estimates {
            dead_time_s: 0.107,
            dead_time_at_limit: false,
            flow_gain_ratio: 0.8,
            supply_pa: 11.0e6,
            inertia_kg_m2: 1.2,
            damping_nm_s_rad: 4.0,
            gravity_torque_nm: 23.5,
            external_torque_nm: 0.5,
            implausible: Some(ehs_telemetry::Implausible::Supply(1.51)),
        },
        warnings: vec![WarningInfo {
            code: 201,
            kind: "DeadTimeOutsideBand".into(),
            message: "dead-time estimate 0.112 s".into(),
        }],
        limits: Some(ehs_safety::LimitsParams::default()),
        config_sha256: "0123abcd".into(),
        joints: Vec::new(),
        buses: Vec::new(),
    }
}

fn velocity_fault(value: Option<f64>) -> FaultInfo {
    FaultInfo {
        joint: "hip".into(),
        code: 302,
        kind: "VelocityLimit".into(),
        category: 1,
        reason: "joint speed beyond its limit".into(),
        value,
    }
}

fn every_request() -> Vec<(Request, &'static str)> {
    vec![
        (Request::Status, r#"{"cmd":"status"}"#),
        (Request::Arm, r#"{"cmd":"arm"}"#),
        (Request::Start { trajectory: None }, r#"{"cmd":"start"}"#),
        (
            Request::Start {
                trajectory: Some("gait".into()),
            },
            r#"{"cmd":"start","trajectory":"gait"}"#,
        ),
        (Request::Stop, r#"{"cmd":"stop"}"#),
        (Request::Estop, r#"{"cmd":"estop"}"#),
        (Request::Reset, r#"{"cmd":"reset"}"#),
        (Request::Reload, r#"{"cmd":"reload"}"#),
        (
            Request::Trajectory {
                name: "excitation".into(),
                joint: None,
            },
            r#"{"cmd":"trajectory","name":"excitation"}"#,
        ),
        (
            Request::UploadTrajectory {
                name: "/data/walk.csv".into(),
                csv: "time_s,angle_rad\n0,0\n1,0.1\n".into(),
                joint: None,
            },
            r#"{"cmd":"upload-trajectory","name":"/data/walk.csv","csv":"time_s,angle_rad\n0,0\n1,0.1\n"}"#,
        ),
        (
            Request::Telemetry {
                rate_hz: None,
                joint: None,
            },
            r#"{"cmd":"telemetry"}"#,
        ),
        (
            Request::Telemetry {
                rate_hz: Some(200),
                joint: None,
            },
            r#"{"cmd":"telemetry","rate_hz":200}"#,
        ),
        (
            Request::Telemetry {
                rate_hz: None,
                joint: Some("left".into()),
            },
            r#"{"cmd":"telemetry","joint":"left"}"#,
        ),
    ]
}

#[test]
fn every_request_round_trips_in_its_documented_form() {
    for (request, wire) in every_request() {
        let json = serde_json::to_string(&request).unwrap();
        assert_eq!(json, wire);
        assert_eq!(Request::from_line(wire.as_bytes()).unwrap(), request);
    }
}

#[test]
fn every_response_round_trips() {
    let responses = [
        Response::done(),
        Response::message("arming: waiting for valid sensor frames"),
        Response::status(status(None)),
        Response::status(status(Some(velocity_fault(Some(4.5))))),
        Response::status(status(Some(velocity_fault(None)))),
        Response::Telemetry { rate_hz: 50 },
        Response::error("Arm refused while faulted: reset first"),
    ];
    for response in responses {
        let json = serde_json::to_string(&response).unwrap();
        let back: Response = serde_json::from_str(&json).unwrap();
        assert_eq!(back, response, "{json}");
    }
}

#[test]
fn responses_have_the_documented_flat_form() {
    assert_eq!(
        serde_json::to_string(&Response::done()).unwrap(),
        r#"{"ok":true,"schema_version":4}"#
    );
    assert_eq!(
        serde_json::to_string(&Response::error("no")).unwrap(),
        r#"{"ok":false,"schema_version":4,"error":"no"}"#
    );
    assert_eq!(
        serde_json::to_string(&Response::Telemetry { rate_hz: 20 }).unwrap(),
        r#"{"ok":true,"schema_version":4,"rate_hz":20}"#
    );
    let json = serde_json::to_string(&Response::status(status(None))).unwrap();
    assert!(
        json.starts_with(
            r#"{"ok":true,"schema_version":4,"state":"faulted","fault":null,"degraded":true,"#
        ),
        "{json}"
    );
    assert!(json.contains(r#""wakeup_latency_us":{"p50":10.0,"p99":20.0,"#));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["estimates"]["supply_pa"], 11.0e6);
    assert_eq!(
        v["estimates"]["implausible"],
        serde_json::json!({"estimate": "supply", "ratio": 1.51})
    );
}

#[test]
fn telemetry_line_round_trips_and_nan_travels_as_null() {
    let line = TelemetryLine {
        t_s: 1.001,
        state: ehs_telemetry::StateCode::Running,
        theta_deg: 10.0,
        ref_deg: 10.5,
        current_ma: 4.25,
        pl_mpa: 2.5,
        latency_us: 7.0,
        exec_us: 31.0,
        divergence_deg: -0.25,
        dead_time_est_s: 0.1,
    };
    let json = serde_json::to_string(&line).unwrap();
    assert_eq!(serde_json::from_str::<TelemetryLine>(&json).unwrap(), line);

    let unknown = TelemetryLine {
        theta_deg: f64::NAN,
        ..line
    };
    let json = serde_json::to_string(&unknown).unwrap();
    assert!(json.contains(r#""theta_deg":null"#), "{json}");
    let back: TelemetryLine = serde_json::from_str(&json).unwrap();
    assert!(back.theta_deg.is_nan());
    assert_eq!(back.ref_deg, 10.5);
}

#[test]
fn a_status_with_nan_readings_and_a_nan_fault_value_parses() {
    let mut s = status(Some(velocity_fault(Some(f64::NAN))));
    s.theta_deg = f64::NAN;
    s.wakeup_latency_us.max = f64::INFINITY;
    let json = serde_json::to_string(&Response::status(s)).unwrap();
    let Response::Status(back) = serde_json::from_str(&json).unwrap() else {
        panic!("not a status: {json}");
    };
    assert!(back.theta_deg.is_nan());
    assert!(back.wakeup_latency_us.max.is_nan());
    assert_eq!(back.fault.unwrap().value, None);
}

#[test]
fn an_older_daemons_status_without_estimates_parses() {
    let mut json = serde_json::to_value(Response::status(status(None))).unwrap();
    for key in ["divergence_deg", "estimates", "warnings"] {
        json.as_object_mut().unwrap().remove(key);
    }
    let Response::Status(back) = serde_json::from_value(json).unwrap() else {
        panic!("not a status");
    };
    assert!(back.divergence_deg.is_nan() && back.estimates.dead_time_s.is_nan());
    assert!(back.warnings.is_empty() && back.estimates.implausible.is_none());
}

#[test]
fn newer_daemon_fields_are_ignored_by_the_client() {
    let json = r#"{"ok":true,"message":"armed","extra":1}"#;
    assert_eq!(
        serde_json::from_str::<Response>(json).unwrap(),
        Response::message("armed")
    );
}

#[test]
fn malformed_responses_are_errors_not_guesses() {
    for bad in [
        "[]",
        r#"{"error":"x"}"#,
        r#"{"ok":"yes"}"#,
        r#"{"ok":false}"#,
        r#"{"ok":true,"state":"running"}"#,
        r#"{"ok":true,"rate_hz":-1}"#,
        r#"{"ok":true,"message":3}"#,
    ] {
        assert!(serde_json::from_str::<Response>(bad).is_err(), "{bad}");
    }
}

fn rejected(line: &[u8]) -> String {
    Request::from_line(line).unwrap_err().to_string()
}

#[test]
fn bad_requests_are_rejected_with_clear_reasons() {
    assert!(rejected(b"{\"cmd\":").starts_with("invalid request: EOF while parsing"));
    assert!(rejected(br#"{"cmd":"launch"}"#).contains("unknown variant `launch`"));
    assert!(rejected(br#"{"cmd":"start","speed":3}"#).contains("unknown field `speed`"));
    assert!(rejected(br#"{"cmd":"status","x":1}"#).contains("unknown field `x`"));
    assert!(rejected(br#"{"name":"sine"}"#).contains("missing field `cmd`"));
    assert!(rejected(br#"{"cmd":"trajectory"}"#).contains("missing field `name`"));
    assert_eq!(rejected(b"\xff\xfe{}"), "request is not valid UTF-8");
    assert!(rejected(b"  \r").starts_with("empty request"));
    assert_eq!(
        rejected(&[b' '; MAX_REQUEST_BYTES + 1]),
        "request longer than 4096 bytes (an upload-trajectory: 1048576)"
    );
    assert!(rejected(br#"{"cmd":"telemetry","rate_hz":-5}"#).contains("invalid value"));
}

#[test]
fn field_values_are_validated() {
    assert_eq!(
        rejected(br#"{"cmd":"telemetry","rate_hz":0}"#),
        "invalid request: rate_hz must be 1 to 1000, got 0"
    );
    assert!(rejected(br#"{"cmd":"telemetry","rate_hz":1001}"#).contains("got 1001"));
    assert_eq!(
        Request::from_line(br#"{"cmd":"telemetry","rate_hz":1000}"#)
            .unwrap()
            .telemetry_rate_hz(),
        Some(1000)
    );
    assert_eq!(
        rejected(br#"{"cmd":"start","trajectory":"zigzag"}"#),
        "invalid request: unknown trajectory `zigzag`: expected sine, step, gait, excitation or a path ending in .csv"
    );
    for name in ["sine", "step", "gait", "excitation"] {
        let line = format!(r#"{{"cmd":"start","trajectory":"{name}"}}"#);
        assert!(Request::from_line(line.as_bytes()).is_ok(), "{name}");
    }
    assert!(Request::from_line(b"{\"cmd\":\"stop\"}\r").is_ok());
}

#[test]
fn default_telemetry_rate() {
    let request = Request::Telemetry {
        rate_hz: None,
        joint: None,
    };
    assert_eq!(request.telemetry_rate_hz(), Some(DEFAULT_TELEMETRY_HZ));
    assert_eq!(Request::Status.telemetry_rate_hz(), None);
}

#[test]
fn a_file_is_never_a_trajectory_name() {
    for name in ["/etc/shadow.csv", "walk.csv", "/d/W.CSV", "/tmp/fifo.csv"] {
        for line in [
            format!(r#"{{"cmd":"trajectory","name":"{name}"}}"#),
            format!(r#"{{"cmd":"start","trajectory":"{name}"}}"#),
        ] {
            let error = rejected(line.as_bytes());
            assert!(
                error.contains("ehsd opens no file a client names"),
                "{error}"
            );
        }
    }
    assert!(
        rejected(br#"{"cmd":"trajectory","name":"/etc/shadow"}"#).contains("unknown trajectory")
    );
}

#[test]
fn only_an_upload_may_be_longer_than_4096_bytes() {
    let csv = format!("time_s,angle_rad\n{}", "0.5,0.1\n".repeat(1000));
    let upload = Request::UploadTrajectory {
        name: "/data/long.csv".into(),
        csv: csv.clone(),
        joint: None,
    };
    let line = serde_json::to_vec(&upload).unwrap();
    assert!(line.len() > MAX_REQUEST_BYTES);
    assert_eq!(Request::from_line(&line).unwrap(), upload);

    let mut status = br#"{"cmd":"status"}"#.to_vec();
    status.resize(MAX_REQUEST_BYTES + 1, b' ');
    assert_eq!(Request::from_line(&status), Err(RequestError::TooLong));

    let huge = Request::UploadTrajectory {
        name: "big.csv".into(),
        csv: "x".repeat(MAX_UPLOAD_BYTES),
        joint: None,
    };
    let line = serde_json::to_vec(&huge).unwrap();
    assert_eq!(Request::from_line(&line), Err(RequestError::TooLong));
}

#[test]
fn an_upload_name_is_one_printable_line() {
    for name in ["", "a\\u001b[2J.csv", "two\\nlines.csv"] {
        let line = format!(r#"{{"cmd":"upload-trajectory","name":"{name}","csv":""}}"#);
        assert!(
            rejected(line.as_bytes()).contains("without control characters"),
            "{name}"
        );
    }
}

#[test]
fn the_schema_version_is_checked_when_given() {
    let with = |v: &str| format!(r#"{{"cmd":"status","schema_version":{v}}}"#);
    assert_eq!(
        Request::from_line(with("4").as_bytes()).unwrap(),
        Request::Status
    );
    assert_eq!(
        rejected(with("5").as_bytes()),
        "the client speaks socket schema_version 5, this ehsd speaks 4: use the ehsctl built with this ehsd"
    );
    assert_eq!(
        rejected(with("\"2\"").as_bytes()),
        "schema_version must be a whole number, got \"2\""
    );
    let response = |json: &str| check_response_schema(&serde_json::from_str(json).unwrap());
    assert!(response(r#"{"ok":true,"schema_version":4}"#).is_ok());
    assert_eq!(
        response(r#"{"ok":true}"#).unwrap_err().to_string(),
        "ehsd speaks socket schema_version 1 (it sends none), this ehsctl speaks 4: use the ehsctl built with this ehsd"
    );
    assert_eq!(
        response(r#"{"ok":true,"schema_version":7}"#)
            .unwrap_err()
            .to_string(),
        "ehsd speaks socket schema_version 7, this ehsctl speaks 4: use the ehsctl built with this ehsd"
    );
}

#[test]
fn operator_commands_are_the_ones_that_move_or_reconfigure() {
    let anyone: Vec<&str> = every_request()
        .into_iter()
        .filter(|(r, _)| !r.needs_operator())
        .map(|(r, _)| r.cmd())
        .collect();
    assert_eq!(
        anyone,
        ["status", "estop", "telemetry", "telemetry", "telemetry"]
    );
    for (request, wire) in every_request() {
        assert!(
            wire.contains(&format!(r#""cmd":"{}""#, request.cmd())),
            "{wire}"
        );
    }
}
