//! The stream received on the loopback: fields, decimation and counted send errors, on
//! the records' (simulated) time.

use std::net::UdpSocket;
use std::time::Duration;

use ehs_stream::{Counters, Outcome, Stream};
use ehs_telemetry::Telemetry;
use serde_json::Value;

/// A full record of `cycle` at 1 kHz.
fn record(cycle: u64) -> Telemetry {
    let t_s = cycle as f64 * 1e-3;
    Telemetry {
        cycle,
        t_s,
        state_code: Some(3),
        fault_code: Some(0),
        ref_rad: Some(0.3 * t_s.sin()),
        theta_meas_rad: Some(0.3 * (t_s - 0.1).sin()),
        error_used_rad: Some(1e-4),
        current_a: Some(0.002),
        pl_pa: Some(2.0e6),
        dead_time_est_s: Some(0.1),
        latency_s: Some(1.2e-5),
        theta_true_rad: None,
        ..Telemetry::default()
    }
}

#[test]
fn a_listener_receives_every_fifth_period_as_flat_numeric_json() {
    let listener = UdpSocket::bind("127.0.0.1:0").unwrap();
    // A bound on a lost datagram, never a measurement: loopback delivers at once.
    listener
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let target = listener.local_addr().unwrap().to_string();
    let mut stream = Stream::open(&target, 200.0).unwrap();
    let mut received = Vec::new();
    let mut buf = [0u8; 65_536];
    // 3 s of 1 kHz periods.
    for cycle in 0..3_000 {
        let r = record(cycle);
        match stream.offer(r.t_s, &r) {
            Outcome::Sent => {
                let n = listener.recv(&mut buf).unwrap();
                received.push(serde_json::from_slice::<Value>(&buf[..n]).unwrap());
            }
            Outcome::Skipped => {}
            Outcome::Failed(e) => panic!("send failed: {e}"),
        }
    }
    assert_eq!(
        stream.counters(),
        Counters {
            sent: 600,
            send_errors: 0
        }
    );
    assert_eq!(received.len(), 600);
    for (i, d) in received.iter().enumerate() {
        let o = d.as_object().unwrap();
        assert!(o.values().all(Value::is_number), "{d}");
        assert_eq!(o["cycle"], 5 * i as u64);
        let t = o["timestamp"].as_f64().unwrap();
        assert!((t - 0.005 * i as f64).abs() < 1e-9, "{t}");
        assert_eq!(o["t_s"], o["timestamp"]);
        assert_eq!(o["state_code"], 3);
        // Absent values are left out.
        assert!(!o.contains_key("theta_true_rad"));
        assert_eq!(o.len(), 12, "{d}");
    }
}

#[test]
fn nobody_listening_is_counted_never_an_error() {
    // A port that was just free: nobody listens there.
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut stream = Stream::open(&format!("127.0.0.1:{port}"), 1_000.0).unwrap();
    let mut failed = 0;
    for cycle in 0..50 {
        let r = record(cycle);
        if let Outcome::Failed(e) = stream.offer(r.t_s, &r) {
            assert_eq!(e.kind(), std::io::ErrorKind::ConnectionRefused);
            failed += 1;
        }
    }
    let c = stream.counters();
    assert_eq!(c.sent + c.send_errors, 50);
    assert_eq!(c.send_errors, failed);
    assert!(c.send_errors > 0, "the refusals are counted: {c:?}");
}
