//! The selftest runs the configured loop on its own thread and summarises it.

use std::time::Duration;

use ehs_rt::{Policy, RtConfig, SelftestError, Step, selftest};

#[test]
fn selftest_runs_and_summarises_the_loop() {
    let cfg = RtConfig {
        prefault_stack_bytes: 128 << 10,
        ..RtConfig::default()
    };
    let r = selftest(&cfg, Duration::from_millis(300)).unwrap();
    assert_eq!(r.period_ns, 1_000_000);
    assert_eq!(r.cycles.cycles, 300);
    assert_eq!(r.samples, 300);
    assert_eq!(r.dropped_samples, 0);
    let l = r.wakeup_latency_us;
    assert!(0.0 < l.p50 && l.p50 <= l.p99 && l.p99 <= l.p999 && l.p999 <= l.max);
    // The histogram's maximum agrees with the RT side's own (to its 0.1 % resolution).
    let rt_max_us = r.cycles.max_latency_ns as f64 / 1e3;
    assert!(
        (l.max - rt_max_us).abs() <= rt_max_us * 1e-3 + 1e-3,
        "{l} vs {rt_max_us}"
    );

    // The report describes the selftest thread itself.
    let t = &r.report.thread;
    assert_eq!(t.requested_priority, 80);
    assert_eq!(t.prefault_stack, Step::Done);
    if t.scheduling == Step::Done {
        assert_eq!(
            t.effective.map(|s| (s.policy, s.priority)),
            Some((Policy::Fifo, 80))
        );
    }
    assert_eq!(r.gate, r.report.gate());
    assert_eq!(r.passed(), r.gate.passed() && r.cycles.deadline_faults == 0);

    let text = r.to_string();
    assert!(text.contains("selftest: 300 cycles at 1000 us"), "{text}");
    assert!(text.contains("wake-up latency   p50 "), "{text}");
    let verdict = if r.passed() {
        "selftest          PASS"
    } else {
        "selftest          FAIL"
    };
    assert!(text.contains(verdict), "{text}");
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["cycles"]["cycles"], 300);
    assert!(json["wakeup_latency_us"]["p99"].as_f64().is_some());
    assert_eq!(json["schema_version"], ehs_rt::SELFTEST_SCHEMA_VERSION);
}

#[test]
fn invalid_config_and_too_short_duration_are_errors() {
    let bad = RtConfig {
        priority: 0,
        ..RtConfig::default()
    };
    let e = selftest(&bad, Duration::from_secs(1)).unwrap_err();
    assert!(
        matches!(e, SelftestError::Config(ref i) if i.key == "priority"),
        "{e}"
    );
    let e = selftest(&RtConfig::default(), Duration::from_micros(999)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "selftest duration 0.000999 s is shorter than one period"
    );
}
