//! A complete recording read back with the `mcap` crate's reader.

use std::collections::BTreeMap;

use ehs_mcap::{Options, Recorder, log_time_ns, sha256_hex};
use ehs_telemetry::{Event, LatencyStats, Telemetry};

use crate::run::{self, CONFIG, RELOAD_CYCLE, RELOADED, STATES, SharedFile};

const CYCLES: u64 = 5_000;

/// A 5 s run at 1 kHz, finished: the file's bytes.
fn recorded() -> Vec<u8> {
    let file = SharedFile::default();
    let mut r = Recorder::new(file.clone(), Options::default()).unwrap();
    let (channels, _) = run::record(&mut r, "", CYCLES, |_, _| {});
    let end = log_time_ns(CYCLES as f64 * run::PERIOD_S);
    r.write(&channels.latency, end, &run::latency(CYCLES))
        .unwrap();
    r.finish().unwrap();
    file.snapshot()
}

#[test]
fn every_message_reads_back_with_its_schema_and_its_times() {
    let bytes = recorded();
    let mut by_topic: BTreeMap<String, u64> = BTreeMap::new();
    let mut events = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(schema["type"], "object");
        // The wall clock: after 2020-01-01.
        assert!(m.publish_time > 1_577_836_800_000_000_000);
        match m.channel.topic.as_str() {
            "/telemetry" => {
                let t: Telemetry = serde_json::from_slice(&m.data).unwrap();
                let n = by_topic.get("/telemetry").copied().unwrap_or(0);
                assert_eq!(t, run::telemetry(n), "in order, as written");
                assert_eq!(m.log_time, log_time_ns(t.t_s));
            }
            "/events" => {
                let e: Event = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(m.log_time, log_time_ns(e.t_s));
                events.push((e.state.code(), e.state.name()));
            }
            "/latency" => {
                let l: LatencyStats = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(l, run::latency(CYCLES));
                assert_eq!(m.log_time, 5_000_000_000);
            }
            other => panic!("unexpected topic {other}"),
        }
        *by_topic.entry(m.channel.topic.clone()).or_default() += 1;
    }
    let expected: BTreeMap<String, u64> = [
        ("/telemetry".into(), CYCLES),
        ("/events".into(), STATES.len() as u64),
        ("/latency".into(), 1),
    ]
    .into();
    assert_eq!(by_topic, expected);
    let states: Vec<(u8, &str)> = STATES.iter().map(|s| (s.1, s.2)).collect();
    assert_eq!(events, states);
}

#[test]
fn chunks_close_within_every_second_of_log_time() {
    let bytes = recorded();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, CYCLES + STATES.len() as u64 + 1);
    // 5 s of log time, flushed every second (and at the reload's attachment).
    assert!(
        (5..=8).contains(&summary.chunk_indexes.len()),
        "{} chunks",
        summary.chunk_indexes.len()
    );
    for c in &summary.chunk_indexes {
        assert!(
            c.message_end_time - c.message_start_time <= 1_000_000_000,
            "a chunk spans {} ns",
            c.message_end_time - c.message_start_time
        );
    }
}

#[test]
fn the_configuration_is_attached_as_read_and_after_the_reload_with_its_metadata() {
    let bytes = recorded();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let attachments: Vec<_> = summary
        .attachment_indexes
        .iter()
        .map(|i| mcap::read::attachment(&bytes, i).unwrap())
        .collect();
    assert_eq!(attachments.len(), 2);
    for (a, (content, time)) in attachments.iter().zip([
        (CONFIG, 0),
        (RELOADED, log_time_ns(RELOAD_CYCLE as f64 * run::PERIOD_S)),
    ]) {
        assert_eq!(a.name, "config/sim.toml");
        assert_eq!(a.media_type, "application/toml");
        assert_eq!(&*a.data, content);
        assert_eq!(a.log_time, time);
    }
    let metadata: Vec<_> = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&bytes, i).unwrap())
        .collect();
    let names: Vec<&str> = metadata.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["run", "config", "config"]);
    let run = &metadata[0].metadata;
    assert_eq!(run["tool"], "ehsd");
    assert_eq!(
        run["schema_version"],
        ehs_telemetry::SCHEMA_VERSION.to_string()
    );
    assert_eq!(run["backend"], "sim");
    assert!(run["recorder"].contains("mcap-rust/"));
    assert!(run["started_unix_ns"].parse::<u64>().unwrap() > 1_577_836_800_000_000_000);
    let reload = &metadata[2].metadata;
    assert_eq!(reload["reason"], "reload");
    assert_eq!(reload["sha256"], sha256_hex(RELOADED));
    assert_eq!(reload["path"], "config/sim.toml");
}

#[test]
fn runs_under_prefixes_share_one_file_and_one_schema() {
    let file = SharedFile::default();
    let mut r = Recorder::new(file.clone(), Options::default()).unwrap();
    run::record(&mut r, "/smc-sp_gait_d0.100", 100, |_, _| {});
    run::record(&mut r, "/smc_gait_d0.100", 100, |_, _| {});
    r.finish().unwrap();
    let bytes = file.snapshot();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut topics: Vec<&str> = summary
        .channels
        .values()
        .map(|c| c.topic.as_str())
        .collect();
    topics.sort_unstable();
    assert_eq!(
        topics,
        [
            "/smc-sp_gait_d0.100/events",
            "/smc-sp_gait_d0.100/latency",
            "/smc-sp_gait_d0.100/telemetry",
            "/smc_gait_d0.100/events",
            "/smc_gait_d0.100/latency",
            "/smc_gait_d0.100/telemetry",
        ]
    );
    // One schema per message type, shared by both runs.
    assert_eq!(summary.schemas.len(), 3);
}
