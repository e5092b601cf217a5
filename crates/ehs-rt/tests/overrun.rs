//! Overrun detection on the real clock: work longer than the period (functional, not
//! timing-precise: 5 ms of work against a 2 ms period).

use ehs_rt::{Clock, CycleStats, Deadline, MonotonicClock, PeriodicTimer};

const PERIOD_NS: u64 = 2_000_000;
const WORK_NS: u64 = 5_000_000;

fn busy_wait_ns(ns: u64) {
    let clock = MonotonicClock;
    let start = clock.now_ns().unwrap();
    while clock.now_ns().unwrap() - start < ns {
        std::hint::spin_loop();
    }
}

#[test]
fn long_work_is_an_overrun_that_skips_deadlines_and_keeps_the_phase() {
    let mut timer = PeriodicTimer::start(PERIOD_NS).unwrap();
    let mut stats = CycleStats::new(2);
    let first = timer.wait().unwrap();
    let origin = first.deadline_ns;
    let mut previous_wake_ns = first.woke_ns;
    for _ in 0..5 {
        busy_wait_ns(WORK_NS);
        let w = timer.wait().unwrap();
        // 5 ms of work from a wake-up at deadline d ends after d + 4 ms: at least the
        // deadlines at d + 2 and d + 4 ms are missed.
        assert!(w.overrun());
        assert!(w.missed_periods >= 2, "{w:?}");
        assert!(w.exec_ns >= WORK_NS, "{w:?}");
        // Resynchronised onto the original grid, to the first deadline at or after the
        // end of the work (as wait() saw it).
        let work_end = previous_wake_ns + w.exec_ns;
        assert_eq!((w.deadline_ns - origin) % PERIOD_NS, 0, "{w:?}");
        assert!(w.deadline_ns >= work_end && w.deadline_ns < work_end + PERIOD_NS);
        previous_wake_ns = w.woke_ns;
        assert!(w.woke_ns >= w.deadline_ns);
        // Two or more deadlines missed in a row: a deadline fault at once.
        assert!(matches!(stats.record(&w), Deadline::Fault { consecutive } if consecutive >= 2));
    }
    let c = stats.counters();
    assert_eq!((c.cycles, c.overruns, c.deadline_faults), (5, 5, 5));
    assert!(c.missed_deadlines >= 10);
    assert!(c.max_exec_ns >= WORK_NS);

    // Without work the loop is back on time (within a few cycles even on a busy machine)
    // and the run of missed deadlines resets.
    let recovered = (0..100).any(|_| stats.record(&timer.wait().unwrap()) == Deadline::Met);
    assert!(recovered);
    assert_eq!(stats.counters().consecutive_missed, 0);
    assert!(stats.counters().worst_consecutive_missed >= 10);
}
