//! `[bus]` TOML: the documented example parses and validates; defaults,
//! unknown keys and missing required keys behave as documented.

use ehs_protocol::{DataIds, MessageIds, ProtocolConfig, Timing};
use serde::Deserialize;

const DOC: &str = include_str!("../../../../docs/protocol.md");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    bus: ProtocolConfig,
}

fn parse(text: &str) -> Result<ProtocolConfig, String> {
    toml::from_str::<File>(text)
        .map(|f| f.bus)
        .map_err(|e| e.to_string())
}

fn doc_example() -> &'static str {
    let start = DOC
        .find("```toml\n")
        .unwrap_or_else(|| panic!("no toml block"))
        + 8;
    let len = DOC[start..]
        .find("```")
        .unwrap_or_else(|| panic!("unterminated block"));
    &DOC[start..start + len]
}

#[test]
fn documented_example_parses_validates_and_keeps_defaults() {
    let cfg = parse(doc_example()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg.validate(), Ok(()));
    assert_eq!(cfg.rated_current_a, 0.05);
    assert_eq!(cfg.max_delta_counter, 3);
    assert_eq!(cfg.resync_frames, 2);
    assert_eq!(cfg.ids, MessageIds::default());
    assert_eq!(cfg.data_ids, DataIds::default());
    assert_eq!(cfg.timing, Timing::default());
    assert_eq!(cfg, ProtocolConfig::new(0.05));
}

#[test]
fn minimal_section_is_all_defaults_and_overrides_apply() {
    let cfg = parse("[bus]\nrated_current_a = 1.5\n").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg, ProtocolConfig::new(1.5));
    let cfg = parse("[bus]\nrated_current_a = 1.5\n[bus.ids]\nsensor = 0x120\n[bus.timing]\nheartbeat_period_us = 10000\n")
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg.ids.sensor, 0x120);
    assert_eq!(cfg.ids.valve_command, 0x100);
    assert_eq!(cfg.timing.heartbeat_period_us, 10_000);
    assert_eq!(cfg.timing.heartbeat_timeout_us, 100_000);
}

#[test]
fn rated_current_is_required() {
    let e = parse("[bus]\nmax_delta_counter = 3\n").unwrap_err();
    assert!(e.contains("rated_current_a"), "{e}");
}

#[test]
fn unknown_keys_are_rejected_at_every_level() {
    for text in [
        "[bus]\nrated_current_a = 1.0\nrated_current = 2.0\n",
        "[bus]\nrated_current_a = 1.0\n[bus.ids]\nsensors = 0x101\n",
        "[bus]\nrated_current_a = 1.0\n[bus.data_ids]\nvalve = [0]\n",
        "[bus]\nrated_current_a = 1.0\n[bus.timing]\nsensor_timeout_ms = 3\n",
    ] {
        let e = parse(text).unwrap_err();
        assert!(e.contains("unknown field"), "{text}: {e}");
    }
}

#[test]
fn data_id_lists_need_sixteen_entries() {
    let e =
        parse("[bus]\nrated_current_a = 1.0\n[bus.data_ids]\nsensor = [1, 2, 3]\n").unwrap_err();
    assert!(e.contains("sensor") || e.contains("16"), "{e}");
}

#[test]
fn serialised_config_reads_back_identical() {
    let mut cfg = ProtocolConfig::new(0.75);
    cfg.data_ids.sensor = core::array::from_fn(|i| 0xC0 + i as u8);
    cfg.timing.sensor_timeout_us = 2500;
    #[derive(serde::Serialize)]
    struct Out<'a> {
        bus: &'a ProtocolConfig,
    }
    let text = toml::to_string(&Out { bus: &cfg }).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(parse(&text), Ok(cfg));
}
