use super::*;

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
