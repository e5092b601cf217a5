use std::io::{self, Cursor, Seek, SeekFrom, Write};

use ehs_telemetry::{Event, LatencyStats, Telemetry};
use serde_json::Value;

use super::*;

/// Checks that `schema` is an object schema every property of which Foxglove reads.
fn assert_foxglove_reads(name: &str, schema: &Value) {
    assert_eq!(schema["type"], "object", "{name}");
    let text = schema.to_string();
    assert!(
        !text.contains("$ref") && !text.contains("oneOf"),
        "{name}: {text}"
    );
    let properties = schema["properties"].as_object().unwrap();
    assert!(!properties.is_empty());
    for (field, p) in properties {
        let t = p["type"].as_str();
        assert!(
            matches!(
                t,
                Some("number" | "integer" | "string" | "boolean" | "object" | "array")
            ),
            "{name}.{field}: {p}"
        );
    }
}

#[test]
fn the_message_schemas_are_in_the_subset_foxglove_reads() {
    assert_foxglove_reads("Telemetry", &json_schema::<Telemetry>());
    assert_foxglove_reads("LatencyStats", &json_schema::<LatencyStats>());
    let event = json_schema::<Event>();
    assert_foxglove_reads("Event", &event);
    assert_eq!(
        event["properties"]["kind"]["enum"],
        serde_json::json!(["state", "fault", "command", "reload", "sink"])
    );
    let telemetry = json_schema::<Telemetry>();
    assert_eq!(telemetry["properties"]["current_a"]["type"], "number");
    assert_eq!(telemetry["properties"]["cycle"]["type"], "integer");
}

#[test]
fn times_convert_to_nanoseconds_without_panicking() {
    assert_eq!(log_time_ns(1.5), 1_500_000_000);
    assert_eq!(log_time_ns(0.001), 1_000_000);
    assert_eq!(log_time_ns(f64::NAN), 0);
    assert_eq!(log_time_ns(-3.0), 0);
    assert_eq!(log_time_ns(f64::INFINITY), u64::MAX);
}

#[test]
fn sha256_is_the_standard_one() {
    assert_eq!(
        sha256_hex(b"abc"),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
}

/// A file that fails once `limit` bytes have been written (a full disk).
struct FullDisk {
    inner: Cursor<Vec<u8>>,
    limit: u64,
}

impl Write for FullDisk {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.inner.position() + buf.len() as u64 > self.limit {
            return Err(io::Error::from_raw_os_error(28));
        }
        self.inner.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Seek for FullDisk {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.inner.seek(pos)
    }
}

#[test]
fn a_full_disk_is_an_error_never_a_panic() {
    for limit in [0, 8, 100, 2_000, 20_000] {
        let out = FullDisk {
            inner: Cursor::new(Vec::new()),
            limit,
        };
        let Ok(mut r) = Recorder::new(out, Options::default()) else {
            continue;
        };
        let mut failed = false;
        let result = (|| {
            let ch = RunChannels::add(&mut r, "")?;
            for cycle in 0..5_000 {
                let t = Telemetry {
                    cycle,
                    t_s: cycle as f64 * 1e-3,
                    current_a: Some(0.001),
                    ..Telemetry::default()
                };
                r.write(&ch.telemetry, log_time_ns(t.t_s), &t)?;
            }
            Ok::<(), Error>(())
        })();
        if let Err(e) = result {
            failed = true;
            assert!(e.to_string().contains("MCAP"), "{e}");
        }
        let finished = r.finish();
        assert!(failed || finished.is_err(), "limit {limit}: no error");
    }
}
