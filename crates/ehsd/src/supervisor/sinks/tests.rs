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
