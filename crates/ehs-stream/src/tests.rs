use super::*;

/// How many of `n` records at `record_hz` a decimator at `rate_hz` keeps.
fn kept(n: u64, record_hz: f64, rate_hz: f64) -> Vec<u64> {
    let mut d = Decimator::new(rate_hz);
    (0..n).filter(|&k| d.take(k as f64 / record_hz)).collect()
}

#[test]
fn decimation_keeps_one_record_per_slot_of_the_records_time() {
    // 1 kHz to 200 Hz: every fifth, starting with the first.
    let k = kept(3_000, 1_000.0, 200.0);
    assert_eq!(k.len(), 600);
    assert!(
        k.iter().enumerate().all(|(i, &c)| c == 5 * i as u64),
        "{k:?}"
    );
    // A rate that does not divide the records': 333 per second.
    assert_eq!(kept(3_000, 1_000.0, 333.0).len(), 999);
    // At or above the records' rate: all of them.
    assert_eq!(kept(1_000, 1_000.0, 1_000.0).len(), 1_000);
    assert_eq!(kept(1_000, 1_000.0, 5_000.0).len(), 1_000);
}

#[test]
fn decimation_skips_times_that_are_not_usable() {
    let mut d = Decimator::new(200.0);
    assert!(!d.take(f64::NAN));
    assert!(!d.take(-1.0));
    assert!(!d.take(f64::INFINITY));
    assert!(d.take(1.0));
    // Backwards or within the same slot: not again.
    assert!(!d.take(0.5));
    assert!(!d.take(1.004));
    assert!(d.take(1.005));
}

#[derive(Serialize)]
struct Mixed {
    angle_rad: f64,
    missing: Option<f64>,
    nan: f64,
    flag: bool,
    count: u32,
    name: &'static str,
    nested: [f64; 2],
    timestamp: f64,
}

#[test]
fn a_datagram_is_one_flat_object_of_numbers_with_the_timestamp() {
    let bytes = datagram(
        2.5,
        &Mixed {
            angle_rad: 0.25,
            missing: None,
            nan: f64::NAN,
            flag: true,
            count: 7,
            name: "x",
            nested: [1.0, 2.0],
            timestamp: 99.0,
        },
    )
    .unwrap();
    let v: Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(
        v,
        serde_json::json!({"timestamp": 2.5, "angle_rad": 0.25, "flag": 1, "count": 7})
    );
    // Not an object: the timestamp alone.
    let v: Value = serde_json::from_slice(&datagram(1.0, &3.0).unwrap()).unwrap();
    assert_eq!(v, serde_json::json!({"timestamp": 1.0}));
}

#[test]
fn several_joints_share_a_datagram_with_their_keys_prefixed() {
    let joint = |angle_rad: f64| serde_json::json!({"angle_rad": angle_rad, "timestamp": 9.0});
    let mut buf = Vec::new();
    datagram_into(
        &mut buf,
        0.5,
        &[("left", joint(0.1)), ("right", joint(-0.2))],
    )
    .unwrap();
    let v: Value = serde_json::from_slice(&buf).unwrap();
    assert_eq!(
        v,
        serde_json::json!({"timestamp": 0.5, "left.angle_rad": 0.1, "right.angle_rad": -0.2})
    );
}

#[test]
fn bad_targets_and_rates_are_errors() {
    for target in [
        "",
        "localhost",
        "127.0.0.1",
        "127.0.0.1:notaport",
        "[::1",
        "host.invalid:9870",
    ] {
        let e = Stream::open(target, 200.0).unwrap_err();
        assert!(matches!(e, OpenError::Target { .. }), "{target}: {e}");
    }
    for rate in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e5] {
        assert!(matches!(
            Stream::open("127.0.0.1:9", rate),
            Err(OpenError::Rate(_))
        ));
    }
}
