use std::path::Path;

use super::*;
use ehs_loop::telemetry::StateCode;

/// A sink that fails at its `fail_at`-th record, counting what it took.
struct Flaky {
    taken: std::rc::Rc<std::cell::Cell<u64>>,
    fail_at: u64,
}

impl Sink for Flaky {
    fn name(&self) -> &'static str {
        "flaky"
    }

    fn take(&mut self, _: &CycleRecord, _: &Config) -> Result<()> {
        self.taken.set(self.taken.get() + 1);
        if self.taken.get() == self.fail_at {
            anyhow::bail!("disk full");
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

#[test]
fn a_failing_sink_is_stopped_reported_once_and_the_others_go_on() {
    let (bad, good) = (Default::default(), Default::default());
    let sinks: Vec<Box<dyn Sink>> = vec![
        Box::new(Flaky {
            taken: std::rc::Rc::clone(&bad),
            fail_at: 3,
        }),
        Box::new(Flaky {
            taken: std::rc::Rc::clone(&good),
            fail_at: u64::MAX,
        }),
    ];
    let mut sinks = Sinks::with(sinks);
    let config = Config::default();
    for cycle in 1..=10 {
        let r = CycleRecord {
            cycle,
            t_s: cycle as f64 * 1e-3,
            ..CycleRecord::default()
        };
        sinks.take(&r, &config);
    }
    sinks.finish();
    assert_eq!((bad.get(), good.get()), (3, 10));
    let failures = sinks.failures();
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert_eq!(failures[0].sink, "flaky");
    assert_eq!(failures[0].error, "disk full");
    assert_eq!(failures[0].records_lost, 7);
    assert!((failures[0].t_s - 3e-3).abs() < 1e-12);
}

/// A sink that keeps the notes it is told, and fails on a command note if asked.
struct Listener {
    heard: std::rc::Rc<std::cell::RefCell<Vec<String>>>,
    fail_on_command: bool,
}

impl Sink for Listener {
    fn name(&self) -> &'static str {
        if self.fail_on_command {
            "deaf"
        } else {
            "listener"
        }
    }

    fn take(&mut self, _: &CycleRecord, _: &Config) -> Result<()> {
        Ok(())
    }

    fn note(&mut self, note: &Note<'_>) -> Result<()> {
        self.heard.borrow_mut().push(match note {
            Note::Command(line) => format!("command {line}"),
            Note::Reload(r) => format!("reload {}", r.is_ok()),
            Note::SinkFailed(f) => format!("failed {}", f.sink),
            Note::End(l) => format!("end {}", l.cycles),
        });
        if self.fail_on_command && matches!(note, Note::Command(_)) {
            anyhow::bail!("cannot write");
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }

    fn report(&self) -> Option<serde_json::Value> {
        Some(serde_json::json!(self.heard.borrow().len()))
    }
}

#[test]
fn notes_reach_every_sink_and_one_that_fails_on_a_note_is_stopped_and_told_to_the_rest() {
    let (deaf, good) = (Default::default(), Default::default());
    let sinks: Vec<Box<dyn Sink>> = vec![
        Box::new(Listener {
            heard: std::rc::Rc::clone(&deaf),
            fail_on_command: true,
        }),
        Box::new(Listener {
            heard: std::rc::Rc::clone(&good),
            fail_on_command: false,
        }),
    ];
    let mut sinks = Sinks::with(sinks);
    sinks.note(&Note::Reload(Ok(b"x")));
    sinks.note(&Note::Command("arm: accepted"));
    sinks.note(&Note::End(&ehs_telemetry::LatencyStats {
        cycles: 7,
        ..Default::default()
    }));
    sinks.finish();
    assert_eq!(*deaf.borrow(), ["reload true", "command arm: accepted"]);
    assert_eq!(
        *good.borrow(),
        [
            "reload true",
            "command arm: accepted",
            "failed deaf",
            "end 7"
        ]
    );
    assert_eq!(sinks.failures().len(), 1);
    assert_eq!(sinks.failures()[0].error, "cannot write");
    // Only the sink that finished reports.
    let reports: Vec<_> = sinks.reports().keys().copied().collect();
    assert_eq!(reports, ["listener"]);
}

/// A configuration whose files are in `dir`, with the disk cap `cap_mb`.
fn capped(dir: &Path, cap_mb: f64) -> Config {
    let mut config = Config::default();
    config.daemon.socket_path = dir.join("ehsd.sock").display().to_string();
    config.safety.black_box_dir = dir.join("blackbox").display().to_string();
    config.telemetry.disk_cap_mb = cap_mb;
    config
}

fn open(config: &Config) -> Sinks {
    let outputs = Outputs {
        config_path: Path::new("unused.toml"),
        plots: None,
        mcap: None,
    };
    Sinks::open(config, outputs).unwrap()
}

/// Records every 0.1 s from `from_s` to `to_s` in `state`.
fn feed(sinks: &mut Sinks, config: &Config, from_s: f64, to_s: f64, state: StateCode) {
    let mut t_s = from_s;
    while t_s < to_s {
        let r = CycleRecord {
            cycle: (t_s * 10.0).round() as u64,
            t_s,
            state,
            fault_code: if state == StateCode::EStopped { 101 } else { 0 },
            ..CycleRecord::default()
        };
        sinks.take(&r, config);
        t_s += 0.1;
    }
}

#[test]
fn a_running_csv_over_the_disk_cap_fails_like_a_full_disk_and_the_other_sinks_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("telemetry.csv");
    // 1000 bytes: the header and a few rows; a 1 MB cap takes the same records.
    for (cap_mb, fails) in [(0.001, true), (1.0, false)] {
        let mut config = capped(dir.path(), cap_mb);
        config.telemetry.csv_path = csv.display().to_string();
        let mut sinks = open(&config);
        feed(&mut sinks, &config, 0.0, 20.0, StateCode::Disabled);
        sinks.finish();
        let failures = sinks.failures();
        assert_eq!(!failures.is_empty(), fails, "{cap_mb} MB: {failures:?}");
        let size = std::fs::metadata(&csv).unwrap().len();
        if fails {
            assert_eq!(failures.len(), 1, "{failures:?}");
            assert_eq!(failures[0].sink, "telemetry CSV");
            let e = &failures[0].error;
            assert!(
                e.contains("over the disk cap ([telemetry] disk_cap_mb = 0.001 MB, 1000 bytes)"),
                "{e}"
            );
            assert!(size <= 1_000, "{size} bytes");
            // The disk cap itself went on and reported.
            assert!(sinks.reports().contains_key("disk cap"));
        } else {
            assert!(size > 10_000, "{size} bytes");
            // Counted at the sweep of 10 s, and listed with its final size.
            let kept = sinks.reports()["disk cap"]["kept_bytes"].as_u64().unwrap();
            assert!(kept > 0 && kept < size, "{kept} of {size} bytes");
            let owner = ehs_retention::Owner::new(&dir.path().join("ehsd.sock"));
            let list = ehs_retention::Manifest::new(&dir.path().join("blackbox"), owner);
            let (entries, _) = list.entries().unwrap();
            assert_eq!(entries.len(), 1, "{entries:?}");
            assert_eq!(entries[0].finished.map(|f| f.bytes), Some(size));
        }
    }
}

#[test]
fn the_black_box_of_a_latched_e_stop_is_kept_over_the_cap_until_the_e_stop_is_reset() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = capped(dir.path(), 0.001);
    // No keep time after the fault: only the latch holds it.
    config.telemetry.keep_fault_s = 0.0;
    let boxes = || -> Vec<_> {
        std::fs::read_dir(dir.path().join("blackbox"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("blackbox-"))
            .collect()
    };
    let mut sinks = open(&config);
    feed(&mut sinks, &config, 0.0, 1.0, StateCode::Running);
    feed(&mut sinks, &config, 1.0, 10.5, StateCode::EStopped);
    // Swept at 10 s, latched: kept.
    assert_eq!(boxes().len(), 1);
    // Reset at 10.5 s; the sweep at 20 s removes it.
    feed(&mut sinks, &config, 10.5, 19.9, StateCode::Disabled);
    assert_eq!(boxes().len(), 1);
    feed(&mut sinks, &config, 19.9, 20.5, StateCode::Disabled);
    assert!(boxes().is_empty(), "{:?}", boxes());
    sinks.finish();
    assert!(sinks.failures().is_empty(), "{:?}", sinks.failures());
    let report = &sinks.reports()["disk cap"];
    assert_eq!(report["removed_files"], 1, "{report}");
    assert_eq!(report["fault_kept_files"], 0, "{report}");
}
