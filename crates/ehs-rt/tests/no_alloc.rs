//! The RT side of a cycle (periodic wait, deadline statistics, sample push, the overrun
//! and full-ring paths included) must not touch the heap after start-up.

use ehs_alloc_count::allocations_during;
use ehs_rt::{Clock, CycleSample, CycleStats, MonotonicClock, PeriodicTimer, sample_channel};

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

fn busy_wait_ns(ns: u64) {
    let clock = MonotonicClock;
    let start = clock.now_ns().unwrap();
    while clock.now_ns().unwrap() - start < ns {
        std::hint::spin_loop();
    }
}

#[test]
fn counting_allocator_sees_allocations() {
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn rt_cycle_does_not_allocate() {
    const PERIOD_NS: u64 = 500_000;
    // Start-up (allowed to allocate): a small ring so that the drop path runs too.
    let (mut sink, mut recorder) = sample_channel(64).unwrap();
    let mut stats = CycleStats::new(2);
    let mut timer = PeriodicTimer::start(PERIOD_NS).unwrap();
    timer.wait().unwrap();

    let mut overruns = 0;
    let allocations = allocations_during(|| {
        for cycle in 1..=200u64 {
            let wake = timer.wait().unwrap();
            if wake.overrun() {
                overruns += 1;
            }
            stats.record(&wake);
            sink.push(CycleSample::new(cycle, &wake));
            std::hint::black_box(timer.since_wake_ns().unwrap());
            // Every 50th cycle overruns on purpose.
            if cycle % 50 == 0 {
                busy_wait_ns(3 * PERIOD_NS);
            }
        }
    });
    assert_eq!(allocations, 0);
    // The paths that must not allocate were really taken.
    assert!(overruns >= 3, "{overruns} overruns");
    assert!(sink.dropped() > 0);
    assert_eq!(stats.counters().cycles, 200);
    assert_eq!(recorder.drain(), 64);
}
